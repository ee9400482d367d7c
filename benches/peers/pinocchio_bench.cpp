// C++ Pinocchio peer benchmark, for a side-by-side with our Rust criterion benches
// (benches/dynamics.rs, ids rnea/<robot>, crba/<robot>, aba/<robot>,
// jacobian/<robot>, coriolis/<robot>, rnea_derivatives/<robot>,
// aba_derivatives/<robot>).
//
// Build with benches/peers/build.sh; run as
//   build/pinocchio_bench [--data DIR] [--batches N] [--rounds R] [--only A,B,...] [robot ...]
// Default robots: panda ur5 anat.  For each robot it loads
//   DIR/<robot>.model.txt   Pinocchio text archive of the (reduced) model, written
//                            by scripts/gen_reference.py --peer-dir (model.saveToText)
//   DIR/<robot>.states.txt  "nq nv nstates tip_frame_id", then per state
//                            q v a tau rnea_ref aba_ref (whitespace separated)
// checks rnea/aba against the reference values, then prints one line per
// algorithm and robot (only the algorithms named by --only, if given):
//   <algorithm> <robot> <ns per call>
// where ns per call is the median over N batches (default 1000); a batch calls the
// algorithm once on each state in turn (cycling through the states) and is timed as
// a whole. The median is taken R times (default 3) and the smallest one is printed.
//
// Everything is instantiated from Pinocchio's headers (no
// PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION, no libpinocchio_*.so), so the whole
// program is built with -march=native consistently: mixing -march=native code with
// the wheel's prebuilt libraries (Eigen alignment differs) crashes.

#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace pin = pinocchio;
using VectorXd = Eigen::VectorXd;

struct States
{
  int nq = 0, nv = 0, n = 0;
  pin::FrameIndex tip = 0;
  std::vector<VectorXd> q, v, a, tau, rnea_ref, aba_ref;
};

static States load_states(const std::string & path)
{
  std::ifstream in(path);
  if (!in)
    throw std::runtime_error("cannot open " + path);
  States s;
  std::size_t tip;
  in >> s.nq >> s.nv >> s.n >> tip;
  s.tip = tip;
  auto read = [&](int len) {
    VectorXd x(len);
    for (int i = 0; i < len; ++i)
      in >> x[i];
    return x;
  };
  for (int k = 0; k < s.n; ++k)
  {
    s.q.push_back(read(s.nq));
    s.v.push_back(read(s.nv));
    s.a.push_back(read(s.nv));
    s.tau.push_back(read(s.nv));
    s.rnea_ref.push_back(read(s.nv));
    s.aba_ref.push_back(read(s.nv));
  }
  if (!in)
    throw std::runtime_error("short read in " + path);
  return s;
}

static volatile double g_sink = 0.0;

// ns/call of `body(k)`: the median over `batches` timed batches of `nstates` calls
// each (k = 0 .. nstates-1), after a warm-up of at least 100 ms; this is done `rounds`
// times and the smallest median is returned (robust to other load on the machine).
template<typename F>
static double bench(int nstates, int batches, int rounds, F && body)
{
  using clk = std::chrono::steady_clock;
  const auto w0 = clk::now();
  while (std::chrono::duration<double>(clk::now() - w0).count() < 0.1)
    for (int k = 0; k < nstates; ++k)
      body(k);
  double best = 1e300;
  std::vector<double> t(batches);
  for (int r = 0; r < rounds; ++r)
  {
    for (int b = 0; b < batches; ++b)
    {
      const auto t0 = clk::now();
      for (int k = 0; k < nstates; ++k)
        body(k);
      const auto t1 = clk::now();
      t[b] = std::chrono::duration<double, std::nano>(t1 - t0).count() / nstates;
    }
    std::nth_element(t.begin(), t.begin() + batches / 2, t.end());
    best = std::min(best, t[batches / 2]);
  }
  return best;
}

int main(int argc, char ** argv)
{
  std::string dir = "benches/peers/build/data";
  int batches = 1000;
  int rounds = 3;
  std::vector<std::string> robots;
  std::string only; // comma-separated algorithm names; empty = all
  for (int i = 1; i < argc; ++i)
  {
    std::string arg = argv[i];
    if (arg == "--data" && i + 1 < argc)
      dir = argv[++i];
    else if (arg == "--batches" && i + 1 < argc)
      batches = std::max(1, std::atoi(argv[++i]));
    else if (arg == "--rounds" && i + 1 < argc)
      rounds = std::max(1, std::atoi(argv[++i]));
    else if (arg == "--only" && i + 1 < argc)
      only = "," + std::string(argv[++i]) + ",";
    else if (arg == "-h" || arg == "--help")
    {
      std::printf(
        "usage: %s [--data DIR] [--batches N] [--rounds R] [--only A,B,...] [robot ...]\n",
        argv[0]);
      return 0;
    }
    else
      robots.push_back(arg);
  }
  if (robots.empty())
    robots = {"panda", "ur5", "anat"};
  auto want = [&](const char * algo) {
    return only.empty() || only.find("," + std::string(algo) + ",") != std::string::npos;
  };

  for (const auto & robot : robots)
  {
    pin::Model model;
    model.loadFromText(dir + "/" + robot + ".model.txt");
    pin::Data data(model);
    const States s = load_states(dir + "/" + robot + ".states.txt");
    if (s.nq != model.nq || s.nv != model.nv || s.tip >= model.frames.size())
    {
      std::fprintf(stderr, "%s: states file does not match the model\n", robot.c_str());
      return 1;
    }

    // sanity check against the Python reference values, relative to 1 + |ref|
    // (random torques on a 36-DOF human's light hands give |ddq| up to 1e8)
    double err_rnea = 0.0, err_aba = 0.0;
    for (int k = 0; k < s.n; ++k)
    {
      pin::rnea(model, data, s.q[k], s.v[k], s.a[k]);
      err_rnea = std::max(
        err_rnea, (data.tau - s.rnea_ref[k]).lpNorm<Eigen::Infinity>()
                    / (1.0 + s.rnea_ref[k].lpNorm<Eigen::Infinity>()));
      pin::aba(model, data, s.q[k], s.v[k], s.tau[k]);
      err_aba = std::max(
        err_aba, (data.ddq - s.aba_ref[k]).lpNorm<Eigen::Infinity>()
                   / (1.0 + s.aba_ref[k].lpNorm<Eigen::Infinity>()));
    }
    if (!(err_rnea < 1e-9 && err_aba < 1e-9))
    {
      std::fprintf(
        stderr, "%s: mismatch with reference: rnea %.3e, aba %.3e\n", robot.c_str(), err_rnea,
        err_aba);
      return 1;
    }
    std::fprintf(
      stderr, "# %s: nq=%d nv=%d states=%d tip=%s  max rel. |rnea-ref|=%.1e |aba-ref|=%.1e\n",
      robot.c_str(), s.nq, s.nv, s.n, model.frames[s.tip].name.c_str(), err_rnea, err_aba);

    pin::Data::Matrix6x J(6, model.nv);
    const int n = s.n;

    double t = 0.0;
    if (want("rnea"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::rnea(model, data, s.q[k], s.v[k], s.a[k]);
        g_sink = g_sink + data.tau[0];
      });
      std::printf("rnea %s %.1f\n", robot.c_str(), t);
    }

    if (want("crba"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::crba(model, data, s.q[k]);
        g_sink = g_sink + data.M(0, 0);
      });
      std::printf("crba %s %.1f\n", robot.c_str(), t);
    }

    if (want("aba"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::aba(model, data, s.q[k], s.v[k], s.tau[k]);
        g_sink = g_sink + data.ddq[0];
      });
      std::printf("aba %s %.1f\n", robot.c_str(), t);
    }

    if (want("jacobian"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::computeJointJacobians(model, data, s.q[k]);
        J.setZero();
        pin::getFrameJacobian(model, data, s.tip, pin::LOCAL_WORLD_ALIGNED, J);
        g_sink = g_sink + J(0, 0);
      });
      std::printf("jacobian %s %.1f\n", robot.c_str(), t);
    }

    if (want("coriolis"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::computeCoriolisMatrix(model, data, s.q[k], s.v[k]);
        g_sink = g_sink + data.C(0, 0);
      });
      std::printf("coriolis %s %.1f\n", robot.c_str(), t);
    }

    if (want("rnea_derivatives"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::computeRNEADerivatives(model, data, s.q[k], s.v[k], s.a[k]);
        g_sink = g_sink + data.dtau_dq(0, 0);
      });
      std::printf("rnea_derivatives %s %.1f\n", robot.c_str(), t);
    }

    if (want("aba_derivatives"))
    {
      t = bench(n, batches, rounds, [&](int k) {
        pin::computeABADerivatives(model, data, s.q[k], s.v[k], s.tau[k]);
        g_sink = g_sink + data.ddq_dq(0, 0);
      });
      std::printf("aba_derivatives %s %.1f\n", robot.c_str(), t);
    }
    std::fflush(stdout);
  }
  return 0;
}
