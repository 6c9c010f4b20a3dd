"""Every Markdown page and figure, rendered from the result objects of the stages below."""
