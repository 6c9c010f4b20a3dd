// The closed loop of a URDF arm in Pinocchio's C++: the native reference of `armsmc bench
// --arm ur5` (issue 26). Independent of armsmc; the same loop as pinocchio_reference.py:
//   e = q - qd, s = kp e + kd e' + gamma sign(e)|e|^mu,
//   a = qd'' - (kp e' + gamma mu |e|^(mu-1) e' + Ks sign(s)) / kd,
//   tau = clip(rnea_nominal(q, q', a), -effort, effort),   q'' = aba_plant(q, q', tau)
// with the plant's last body 10 % heavier (centre of mass and rotational inertia about it
// unchanged), RK4 at dt = 1 ms for T = 10 s on (q, q', z), z' = e*e, J = sum sqrt(z_i);
// qd_i(t) = 0.5 sin((i + 1) t) for joint i = 1 … n, q(0) = q'(0) = 0, kp = 200, kd = 30,
// Ks = 10, gamma = 800, mu = 5 (armsmc's default scenario of a described arm). No friction,
// no armature (the UR5's URDF has none).
//
// Usage: pinocchio_loop URDF [repeats]; prints J (%.17g), the median and the minimum wall
// time of one rollout [ms].
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

namespace pin = pinocchio;
using Vec = Eigen::VectorXd;

int main(int argc, char **argv) {
  if (argc < 2) return 2;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 5;
  pin::Model nominal, plant;
  pin::urdf::buildModel(argv[1], nominal);
  plant = nominal;
  const int last = plant.njoints - 1;
  const pin::Inertia &I = plant.inertias[last];
  plant.inertias[last] = pin::Inertia(1.1 * I.mass(), I.lever(), I.inertia());
  pin::Data dn(nominal), dp(plant);
  const int n = nominal.nv;
  const double kp = 200, kd = 30, Ks = 10, gam = 800, mu = 5, dt = 1e-3;
  const long N = 10000;
  const Vec lim = nominal.effortLimit;
  Vec qd(n), dqd(n), ddqd(n), a(n), tau(n);
  auto f = [&](double t, const Vec &x, Vec &dx) {
    const auto q = x.head(n), v = x.segment(n, n);
    for (int i = 0; i < n; ++i) {
      const double w = i + 2.0;
      qd[i] = 0.5 * std::sin(w * t);
      dqd[i] = 0.5 * w * std::cos(w * t);
      ddqd[i] = -0.5 * w * w * std::sin(w * t);
    }
    for (int i = 0; i < n; ++i) {
      const double e = q[i] - qd[i], de = v[i] - dqd[i], ae = std::fabs(e);
      const double sg = e < 0 ? -1.0 : e > 0 ? 1.0 : 0.0;
      const double s = kp * e + kd * de + gam * sg * std::pow(ae, mu);
      const double ss = s < 0 ? -1.0 : s > 0 ? 1.0 : 0.0;
      a[i] = ddqd[i] - (kp * de + gam * mu * std::pow(ae, mu - 1.0) * de + Ks * ss) / kd;
      dx[2 * n + i] = e * e;
    }
    tau = pin::rnea(nominal, dn, q, v, a);
    tau = tau.cwiseMax(-lim).cwiseMin(lim);
    dx.head(n) = v;
    dx.segment(n, n) = pin::aba(plant, dp, q, v, tau);
  };
  auto rollout = [&]() {
    Vec x = Vec::Zero(3 * n), k1(3 * n), k2(3 * n), k3(3 * n), k4(3 * n), y(3 * n);
    for (long k = 0; k < N; ++k) {
      const double t = k * dt;
      f(t, x, k1);
      y = x + dt / 2 * k1;
      f(t + dt / 2, y, k2);
      y = x + dt / 2 * k2;
      f(t + dt / 2, y, k3);
      y = x + dt * k3;
      f(t + dt, y, k4);
      x += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
      if (!x.allFinite() || x.head(2 * n).cwiseAbs().maxCoeff() > 1e6) return (double)INFINITY;
    }
    return (double)x.tail(n).cwiseSqrt().sum();
  };
  std::vector<double> ms;
  double J = 0;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    J = rollout();
    const auto t1 = std::chrono::steady_clock::now();
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  std::printf("%.17g %.6g %.6g\n", J, ms[ms.size() / 2], ms[0]);
  return 0;
}
