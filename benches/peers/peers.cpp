// The C++ peers of the shaketable kernels (benches/peers/run.sh builds and runs this file):
// closed-chain inverse and forward dynamics with Pinocchio (header-only build) and MuJoCo's C
// API on the model `peers` (benches/src/bin/peers.rs) generated from the table TOML, and a
// plain compiled inverse kinematics + Jacobian (a line-by-line port of the NumPy reference,
// python/tests/reference_numpy.py). Agreement with the project's results (states.txt) is
// checked before anything is timed; a peer that does not agree exits non-zero.
//
//   peers <dir> <repeats> [--smoke]
//
// Reads <dir>/model.txt, geometry.txt, states.txt; writes <dir>/peers.json.

#include <Eigen/Dense>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <mujoco/mujoco.h>

#include <algorithm>
#include <array>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
namespace pin = pinocchio;

// ---------------------------------------------------------------------------------------
// Model and states as written by the `peers` binary.

struct Joint {
  std::string kind;  // free | hinge | slide
  Vector3d axis;
};

struct Body {
  std::string name;
  int parent;
  Vector3d pos, com;
  double mass;
  Matrix3d inertia;
  std::vector<Joint> joints;
};

struct Closure {
  int a, b;
  Vector3d pa, pb;
};

struct Model {
  Vector3d gravity;
  std::vector<Body> bodies;
  std::vector<int> actuators;  // body index of each actuator's slide, S1..T3
  std::vector<Closure> closures;
};

static Vector3d read3(std::istream& in) {
  Vector3d v;
  in >> v.x() >> v.y() >> v.z();
  return v;
}

[[noreturn]] static void fail(const std::string& msg) {
  std::cerr << "peers: " << msg << "\n";
  std::exit(2);
}

static Model read_model(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail(path + ": cannot read");
  Model m;
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "gravity") {
      m.gravity = read3(in);
    } else if (key == "body") {
      Body b;
      in >> b.name >> b.parent;
      b.pos = read3(in);
      in >> b.mass;
      b.com = read3(in);
      double xx, xy, xz, yy, yz, zz;
      in >> xx >> xy >> xz >> yy >> yz >> zz;
      b.inertia << xx, xy, xz, xy, yy, yz, xz, yz, zz;
      m.bodies.push_back(b);
    } else if (key == "joint") {
      Joint j;
      in >> j.kind;
      j.axis = read3(in);
      m.bodies.back().joints.push_back(j);
    } else if (key == "actuator") {
      int a;
      in >> a;
      m.actuators.push_back(a);
    } else if (key == "closure") {
      Closure c;
      in >> c.a;
      c.pa = read3(in);
      in >> c.b;
      c.pb = read3(in);
      m.closures.push_back(c);
    } else if (!key.empty()) {
      fail(path + ": unknown line " + key);
    }
    if (!in && !key.empty()) fail(path + ": bad line: " + line);
  }
  return m;
}

struct State {
  Vector3d p, pd, w, pdd, dw;  // P, its velocity and acceleration, ω, ω̇ (base frame)
  Matrix3d r;
  Eigen::Matrix<double, 6, 1> forces, lengths, pose;
  Eigen::Matrix<double, 6, 6> jac;
};

static std::vector<State> read_states(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail(path + ": cannot read");
  std::vector<State> out;
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream in(line);
    State s;
    s.p = read3(in);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) in >> s.r(i, j);
    s.pd = read3(in);
    s.w = read3(in);
    s.pdd = read3(in);
    s.dw = read3(in);
    for (int i = 0; i < 6; ++i) in >> s.forces[i];
    for (int i = 0; i < 6; ++i) in >> s.lengths[i];
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) in >> s.jac(i, j);
    for (int i = 0; i < 6; ++i) in >> s.pose[i];
    if (!in) fail(path + ": bad state line");
    out.push_back(s);
  }
  return out;
}

// ---------------------------------------------------------------------------------------
// Timing: one warm pass, then the least mean thread CPU time per call over `repeats` passes, ns.

// The calling thread's CPU time (what one core spends; other processes taking turns on a
// shared machine do not count), ns.
static double thread_ns() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) * 1e9 + double(t.tv_nsec);
}

static double time_ns(size_t n, int repeats, const std::function<void(size_t)>& f) {
  for (size_t k = 0; k < n; ++k) f(k);
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    double t0 = thread_ns();
    for (size_t k = 0; k < n; ++k) f(k);
    best = std::min(best, (thread_ns() - t0) / double(n));
  }
  return best;
}

static volatile double g_sink = 0.0;

// max that keeps a NaN (std::max drops it, and a NaN must fail the agreement check).
static double worst(double a, double b) { return (std::isnan(a) || std::isnan(b)) ? NAN : std::max(a, b); }

static Matrix3d skew(const Vector3d& v) {
  Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// ---------------------------------------------------------------------------------------
// Pinocchio: the open tree, the closed-loop state, inverse and forward dynamics.

struct PinPeer {
  pin::Model model;
  std::vector<pin::JointIndex> body_joint;  // last joint of each body
  std::vector<int> act_v;                   // velocity index of each actuator
  const Model* src;

  explicit PinPeer(const Model& m) : src(&m) {
    model.gravity.linear(m.gravity);
    for (const Body& b : m.bodies) {
      pin::JointIndex parent = b.parent < 0 ? 0 : body_joint[b.parent];
      pin::SE3 placement(Matrix3d::Identity(), b.pos);
      for (const Joint& j : b.joints) {
        std::string name = b.name + "_" + std::to_string(model.njoints);
        if (j.kind == "free")
          parent = model.addJoint(parent, pin::JointModelFreeFlyer(), placement, name);
        else if (j.kind == "hinge")
          parent = model.addJoint(parent, pin::JointModelRevoluteUnaligned(j.axis), placement, name);
        else if (j.kind == "slide")
          parent = model.addJoint(parent, pin::JointModelPrismaticUnaligned(j.axis), placement, name);
        else
          fail("unknown joint " + j.kind);
        placement = pin::SE3::Identity();
      }
      model.appendBodyToJoint(parent, pin::Inertia(b.mass, b.com, b.inertia), pin::SE3::Identity());
      body_joint.push_back(parent);
    }
    for (int a : m.actuators) act_v.push_back(model.joints[body_joint[a]].idx_v());
  }

  int nc() const { return 3 * int(src->closures.size()); }

  // Stacked world-frame residual of the closures (point a − point b) at the kinematics in `d`.
  void residual(const pin::Data& d, VectorXd& r) const {
    for (size_t k = 0; k < src->closures.size(); ++k) {
      const Closure& c = src->closures[k];
      Vector3d xa = d.oMi[body_joint[c.a]].act(c.pa);
      Vector3d xb = d.oMi[body_joint[c.b]].act(c.pb);
      r.segment<3>(3 * k) = xa - xb;
    }
  }

  // Constraint Jacobian (nc × nv) of the same residual, after joint Jacobians are computed.
  void jacobian(pin::Data& d, MatrixXd& jc, MatrixXd& tmp) const {
    jc.setZero();
    for (size_t k = 0; k < src->closures.size(); ++k) {
      const Closure& c = src->closures[k];
      for (int side = 0; side < 2; ++side) {
        pin::JointIndex j = body_joint[side == 0 ? c.a : c.b];
        const Vector3d& p = side == 0 ? c.pa : c.pb;
        tmp.setZero();
        pin::getJointJacobian(model, d, j, pin::LOCAL_WORLD_ALIGNED, tmp);
        Vector3d r = d.oMi[j].rotation() * p;
        double sgn = side == 0 ? 1.0 : -1.0;
        jc.middleRows<3>(3 * k) += sgn * (tmp.topRows<3>() - skew(r) * tmp.bottomRows<3>());
      }
    }
  }

  // Classical acceleration of the closures' points (a − b) at the kinematics in `d` (with v, a).
  void point_accel(const pin::Data& d, VectorXd& out) const {
    for (size_t k = 0; k < src->closures.size(); ++k) {
      const Closure& c = src->closures[k];
      Vector3d acc[2];
      for (int side = 0; side < 2; ++side) {
        pin::JointIndex j = body_joint[side == 0 ? c.a : c.b];
        const Vector3d& p = side == 0 ? c.pa : c.pb;
        const pin::Motion& v = d.v[j];
        const pin::Motion& a = d.a[j];
        Vector3d vp = v.linear() + v.angular().cross(p);
        Vector3d ap = a.linear() + a.angular().cross(p) + v.angular().cross(vp);
        acc[side] = d.oMi[j].rotation() * ap;
      }
      out.segment<3>(3 * k) = acc[0] - acc[1];
    }
  }
};

// The full closed-loop state (q, v, a) of the tree at one platform state: positions by
// Newton on the closures (the platform fixed), rates and accelerations from the constraint
// Jacobian and its drift. Set-up only, never timed.
struct FullState {
  VectorXd q, v, a;
};

static void platform_q(const State& s, VectorXd& q) {
  Eigen::Quaterniond quat(s.r);
  q.head<3>() = s.p;
  q.segment<4>(3) << quat.x(), quat.y(), quat.z(), quat.w();
}

static bool solve_positions(const PinPeer& pp, pin::Data& d, VectorXd& q) {
  const int nv = pp.model.nv, nc = pp.nc();
  VectorXd r(nc);
  MatrixXd jc(nc, nv), tmp(6, nv);
  for (int it = 0; it < 50; ++it) {
    pin::forwardKinematics(pp.model, d, q);
    pp.residual(d, r);
    if (r.lpNorm<Eigen::Infinity>() < 1e-13) return true;
    pin::computeJointJacobians(pp.model, d, q);
    pp.jacobian(d, jc, tmp);
    MatrixXd jl = jc.rightCols(nv - 6);
    VectorXd dq = jl.fullPivLu().solve(-r);
    // All joints past the free flyer are scalar: q index = v index + 1.
    q.tail(nv - 6) += dq;
  }
  return false;
}

static FullState full_state(const PinPeer& pp, pin::Data& d, const State& s, const VectorXd& q0) {
  const int nv = pp.model.nv, nc = pp.nc();
  FullState fs;
  fs.q = q0;
  platform_q(s, fs.q);
  if (!solve_positions(pp, d, fs.q)) fail("Newton on the loop closures did not converge");
  MatrixXd jc(nc, nv), tmp(6, nv);
  pin::computeJointJacobians(pp.model, d, fs.q);
  pp.jacobian(d, jc, tmp);
  Eigen::FullPivLU<MatrixXd> lu(jc.rightCols(nv - 6));
  // Free flyer: body-frame linear velocity of P and body-frame ω; ddq is the derivative of
  // that body-frame vector.
  Matrix3d rt = s.r.transpose();
  Vector3d vl = rt * s.pd, wl = rt * s.w;
  fs.v = VectorXd::Zero(nv);
  fs.v.head<3>() = vl;
  fs.v.segment<3>(3) = wl;
  fs.v.tail(nv - 6) = lu.solve(-jc.leftCols(6) * fs.v.head<6>());
  fs.a = VectorXd::Zero(nv);
  fs.a.head<3>() = rt * s.pdd - wl.cross(vl);
  fs.a.segment<3>(3) = rt * s.dw;
  // Drift: the closures' point accelerations with the leg accelerations zero.
  VectorXd gamma(nc);
  pin::forwardKinematics(pp.model, d, fs.q, fs.v, fs.a);
  pp.point_accel(d, gamma);
  fs.a.tail(nv - 6) = lu.solve(-gamma);
  // Check: the closures hold to rounding in position, rate and acceleration.
  pin::forwardKinematics(pp.model, d, fs.q, fs.v, fs.a);
  pp.point_accel(d, gamma);
  VectorXd vel = jc * fs.v;
  if (gamma.lpNorm<Eigen::Infinity>() > 1e-9 || vel.lpNorm<Eigen::Infinity>() > 1e-10)
    fail("closed-loop state does not hold");
  return fs;
}

// The dofs other than the actuators' slides.
static std::vector<int> passive_dofs(int nv, const std::vector<int>& act) {
  std::vector<int> out;
  for (int k = 0; k < nv; ++k)
    if (std::find(act.begin(), act.end(), k) == act.end()) out.push_back(k);
  return out;
}

// The force solve of τ = Sᵀ u + Jᵀ λ: the passive rows (the free flyer and every unactuated
// joint, as many as closure rows) give J_Oᵀ λ = τ_O, then u = τ_A − J_Aᵀ λ. `b`, `lu`, `x`
// are preallocated (nc × nc, nc).
static Eigen::Matrix<double, 6, 1> force_solve(const MatrixXd& jc, const VectorXd& tau,
                                               const std::vector<int>& act, const std::vector<int>& passive,
                                               MatrixXd& b, Eigen::PartialPivLU<MatrixXd>& lu, VectorXd& x) {
  const int nc = int(jc.rows());
  for (int r = 0; r < nc; ++r) {
    x[r] = tau[passive[r]];
    for (int c = 0; c < nc; ++c) b(r, c) = jc(c, passive[r]);
  }
  lu.compute(b);
  x = lu.solve(x);
  Eigen::Matrix<double, 6, 1> u;
  for (int i = 0; i < 6; ++i) u[i] = tau[act[i]] - jc.col(act[i]).dot(x);
  return u;
}

// Inverse dynamics: RNEA on the open tree, the closure Jacobian, and the force solve
// τ = Sᵀ u + Jᵀ λ (square: 6 actuators + 3 per closure = nv).
struct PinInverse {
  const PinPeer& pp;
  pin::Data d;
  MatrixXd jc, tmp, a;
  Eigen::PartialPivLU<MatrixXd> lu;
  VectorXd x;
  explicit PinInverse(const PinPeer& p)
      : pp(p), d(p.model), jc(p.nc(), p.model.nv), tmp(6, p.model.nv),
        a(p.nc(), p.nc()), lu(p.nc()), x(p.nc()) {}
  Eigen::Matrix<double, 6, 1> run(const FullState& s) {
    const VectorXd& tau = pin::rnea(pp.model, d, s.q, s.v, s.a);
    // RNEA leaves the joints' world placements alone: this pass computes them and J.
    pin::computeJointJacobians(pp.model, d, s.q);
    pp.jacobian(d, jc, tmp);
    return force_solve(jc, tau, pp.act_v, passive, a, lu, x);
  }
  std::vector<int> passive = passive_dofs(pp.model.nv, pp.act_v);
};

// Forward dynamics: Pinocchio's constrained forward dynamics with the nine point closures.
struct PinForward {
  const PinPeer& pp;
  pin::Data d;
  std::vector<pin::RigidConstraintModel, Eigen::aligned_allocator<pin::RigidConstraintModel>> cm;
  std::vector<pin::RigidConstraintData, Eigen::aligned_allocator<pin::RigidConstraintData>> cd;
  pin::ProximalSettings settings;
  VectorXd tau;
  explicit PinForward(const PinPeer& p) : pp(p), d(p.model), tau(VectorXd::Zero(p.model.nv)) {
    for (const Closure& c : p.src->closures) {
      cm.emplace_back(pin::CONTACT_3D, p.model, p.body_joint[c.a], pin::SE3(Matrix3d::Identity(), c.pa),
                      p.body_joint[c.b], pin::SE3(Matrix3d::Identity(), c.pb), pin::LOCAL);
    }
    for (auto& m : cm) cd.emplace_back(m);
    pin::initConstraintDynamics(pp.model, d, cm, cd);
    settings = pin::ProximalSettings(1e-14, 0.0, 1);
  }
  // Returns (P's acceleration, ω̇) in the base frame.
  Eigen::Matrix<double, 6, 1> run(const FullState& s, const Eigen::Matrix<double, 6, 1>& u) {
    for (int i = 0; i < 6; ++i) tau[pp.act_v[i]] = u[i];
    const VectorXd& ddq = pin::constraintDynamics(pp.model, d, s.q, s.v, tau, cm, cd, settings);
    Matrix3d r = d.oMi[1].rotation();
    Vector3d vl = s.v.head<3>(), wl = s.v.segment<3>(3);
    Eigen::Matrix<double, 6, 1> out;
    out.head<3>() = r * (ddq.head<3>() + wl.cross(vl));
    out.tail<3>() = r * ddq.segment<3>(3);
    return out;
  }
};

// ---------------------------------------------------------------------------------------
// MuJoCo: the same tree in MJCF, the closures as connect equalities made as hard as MuJoCo
// allows (impedance 0.9999 = mjMAXIMP, time constant 2 steps).

static std::string fmt3(const Vector3d& v) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "%.17g %.17g %.17g", v.x(), v.y(), v.z());
  return buf;
}

static std::string mjcf(const Model& m) {
  std::ostringstream x;
  x << "<mujoco model=\"shaketable\">\n"
    << "<compiler angle=\"radian\" inertiafromgeom=\"false\" boundmass=\"0\" boundinertia=\"0\" "
       "balanceinertia=\"false\"/>\n"
    << "<option timestep=\"1e-4\" gravity=\"" << fmt3(m.gravity)
    << "\" integrator=\"Euler\" solver=\"Newton\" iterations=\"100\" tolerance=\"1e-15\" "
       "ls_tolerance=\"1e-12\" jacobian=\"dense\">\n"
    << "<flag contact=\"disable\" energy=\"disable\" warmstart=\"disable\"/>\n</option>\n<worldbody>\n";
  std::function<void(int)> emit = [&](int i) {
    const Body& b = m.bodies[i];
    const Matrix3d& in = b.inertia;
    char buf[512];
    std::snprintf(buf, sizeof buf, "%.17g %.17g %.17g %.17g %.17g %.17g", in(0, 0), in(1, 1), in(2, 2),
                  in(0, 1), in(0, 2), in(1, 2));
    x << "<body name=\"" << b.name << "\" pos=\"" << fmt3(b.pos) << "\">\n";
    x << "<inertial pos=\"" << fmt3(b.com) << "\" mass=\"" << b.mass << "\" fullinertia=\"" << buf << "\"/>\n";
    for (const Joint& j : b.joints) {
      if (j.kind == "free")
        x << "<freejoint/>\n";
      else
        x << "<joint type=\"" << j.kind << "\" axis=\"" << fmt3(j.axis) << "\"/>\n";
    }
    for (size_t c = 0; c < m.bodies.size(); ++c)
      if (m.bodies[c].parent == i) emit(int(c));
    x << "</body>\n";
  };
  for (size_t i = 0; i < m.bodies.size(); ++i)
    if (m.bodies[i].parent < 0) emit(int(i));
  x << "</worldbody>\n<equality>\n";
  for (const Closure& c : m.closures)
    x << "<connect body1=\"" << m.bodies[c.a].name << "\" body2=\"" << m.bodies[c.b].name << "\" anchor=\""
      << fmt3(c.pa) << "\" solref=\"2e-4 1\" solimp=\"0.9999 0.9999 0.001 0.5 2\"/>\n";
  x << "</equality>\n</mujoco>\n";
  return x.str();
}

struct MjPeer {
  mjModel* m = nullptr;
  mjData* d = nullptr;
  std::vector<int> act_v;
  std::vector<int> body_id;  // MuJoCo body id of each model body
  const Model* src;

  MjPeer(const Model& model, const std::string& dir) : src(&model) {
    std::string path = dir + "/model.xml";
    std::ofstream(path) << mjcf(model);
    char err[1000] = "";
    m = mj_loadXML(path.c_str(), nullptr, err, sizeof err);
    if (!m) fail(std::string("MuJoCo: ") + err);
    d = mj_makeData(m);
    for (const Body& b : model.bodies) body_id.push_back(mj_name2id(m, mjOBJ_BODY, b.name.c_str()));
    // The second anchor is the closure's point in body 2 (MuJoCo derives it from qpos0, where
    // the loops are open).
    for (int e = 0; e < m->neq; ++e) {
      const Closure& c = model.closures[e];
      if (m->eq_type[e] != mjEQ_CONNECT || m->eq_obj1id[e] != body_id[c.a] || m->eq_obj2id[e] != body_id[c.b])
        fail("MuJoCo equality order");
      for (int k = 0; k < 3; ++k) {
        m->eq_data[e * mjNEQDATA + k] = c.pa[k];
        m->eq_data[e * mjNEQDATA + 3 + k] = c.pb[k];
      }
    }
    for (int a : model.actuators) {
      int b = body_id[a];
      act_v.push_back(m->jnt_dofadr[m->body_jntadr[b] + m->body_jntnum[b] - 1]);
    }
  }
  ~MjPeer() {
    mj_deleteData(d);
    mj_deleteModel(m);
  }

  // Pinocchio's coordinates to MuJoCo's (the joint order is the same; the free joint takes
  // a w-first quaternion, a base-frame linear velocity and acceleration).
  void set_state(const FullState& s, bool with_acc) {
    const int nv = m->nv;
    Eigen::Quaterniond quat(s.q[6], s.q[3], s.q[4], s.q[5]);
    Matrix3d r = quat.toRotationMatrix();
    for (int k = 0; k < 3; ++k) d->qpos[k] = s.q[k];
    d->qpos[3] = s.q[6];
    d->qpos[4] = s.q[3];
    d->qpos[5] = s.q[4];
    d->qpos[6] = s.q[5];
    for (int k = 7; k < m->nq; ++k) d->qpos[k] = s.q[k];
    Vector3d vl = s.v.head<3>(), wl = s.v.segment<3>(3);
    Vector3d vw = r * vl;
    for (int k = 0; k < 3; ++k) {
      d->qvel[k] = vw[k];
      d->qvel[3 + k] = wl[k];
    }
    for (int k = 6; k < nv; ++k) d->qvel[k] = s.v[k];
    if (with_acc) {
      Vector3d aw = r * (s.a.head<3>() + wl.cross(vl));
      for (int k = 0; k < 3; ++k) {
        d->qacc[k] = aw[k];
        d->qacc[3 + k] = s.a[3 + k];
      }
      for (int k = 6; k < nv; ++k) d->qacc[k] = s.a[k];
    }
  }
};

// Inverse dynamics with MuJoCo's pieces: kinematics, constraint Jacobian (mj_makeConstraint
// on the connect equalities), RNE with accelerations (M q̈ + c), and the same force solve.
struct MjInverse {
  MjPeer& mp;
  MatrixXd a, jc;
  Eigen::PartialPivLU<MatrixXd> lu;
  VectorXd tau, x;
  std::vector<int> passive;
  explicit MjInverse(MjPeer& p)
      : mp(p), a(p.m->nv - 6, p.m->nv - 6), jc(p.m->nv - 6, p.m->nv), lu(p.m->nv - 6), tau(p.m->nv),
        x(p.m->nv - 6), passive(passive_dofs(p.m->nv, p.act_v)) {}
  Eigen::Matrix<double, 6, 1> run(const FullState& s) {
    mjModel* m = mp.m;
    mjData* d = mp.d;
    mp.set_state(s, true);
    mj_kinematics(m, d);
    mj_comPos(m, d);
    mj_collision(m, d);  // resets the constraint arena (contacts are disabled)
    mj_makeConstraint(m, d);
    mj_comVel(m, d);
    mj_rne(m, d, 1, tau.data());
    const int nv = m->nv;
    if (d->nefc != nv - 6) fail("MuJoCo: unexpected constraint count");
    jc = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(d->efc_J, d->nefc, nv);
    return force_solve(jc, tau, mp.act_v, passive, a, lu, x);
  }
};

// Forward dynamics: mj_forward with the actuator forces applied at the slides.
struct MjForward {
  MjPeer& mp;
  explicit MjForward(MjPeer& p) : mp(p) {}
  Eigen::Matrix<double, 6, 1> run(const FullState& s, const Eigen::Matrix<double, 6, 1>& u) {
    mjModel* m = mp.m;
    mjData* d = mp.d;
    mp.set_state(s, false);
    mju_zero(d->qfrc_applied, m->nv);
    for (int i = 0; i < 6; ++i) d->qfrc_applied[mp.act_v[i]] = u[i];
    mj_forward(m, d);
    Eigen::Quaterniond quat(d->qpos[3], d->qpos[4], d->qpos[5], d->qpos[6]);
    Matrix3d r = quat.toRotationMatrix();
    Eigen::Matrix<double, 6, 1> out;
    out << d->qacc[0], d->qacc[1], d->qacc[2], 0, 0, 0;
    out.tail<3>() = r * Vector3d(d->qacc[3], d->qacc[4], d->qacc[5]);
    return out;
  }
};

// ---------------------------------------------------------------------------------------
// Plain compiled IK and Jacobian: reference_numpy.legs / ik / jacobian, one pose at a time.

struct Geometry {
  struct S {
    Vector3d a, b;
  };
  struct T {
    Vector3d pivot, n, c1, c2, c0, d;
    double rod, branch;
  };
  std::vector<S> s;
  std::vector<T> t;
};

static Geometry read_geometry(const std::string& path) {
  std::ifstream f(path);
  if (!f) fail(path + ": cannot read");
  Geometry g;
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "straight") {
      Geometry::S s;
      s.a = read3(in);
      s.b = read3(in);
      g.s.push_back(s);
    } else if (key == "bell") {
      Geometry::T t;
      t.pivot = read3(in);
      t.n = read3(in);
      t.c1 = read3(in);
      t.c2 = read3(in);
      t.c0 = read3(in);
      t.d = read3(in);
      in >> t.rod >> t.branch;
      g.t.push_back(t);
    }
  }
  if (g.s.size() != 3 || g.t.size() != 3) fail(path + ": expected 3 straight and 3 bell lines");
  return g;
}

struct PlainLegs {
  double lengths[6];
  Vector3d s_dir[3], s_arm[3], t_dir[3], rod_dir[3], t_arm[3], c1[3], c2[3];
};

static Matrix3d rotation(double a, double b, double g) {
  double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b), cg = std::cos(g),
         sg = std::sin(g);
  Matrix3d r;
  r << cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa, sg * cb, sg * sb * sa + cg * ca,
      sg * sb * ca - cg * sa, -sb, cb * sa, cb * ca;
  return r;
}

static Vector3d rotate_about(const Vector3d& axis, const Vector3d& v, double th) {
  double c = std::cos(th), s = std::sin(th);
  return v * c + axis.cross(v) * s + axis * axis.dot(v) * (1 - c);
}

static void plain_legs(const Geometry& g, const double* x, PlainLegs& out) {
  Matrix3d r = rotation(x[3], x[4], x[5]);
  Vector3d p(x[0], x[1], x[2]);
  for (int i = 0; i < 3; ++i) {
    out.s_arm[i] = r * g.s[i].b;
    Vector3d v = p + out.s_arm[i] - g.s[i].a;
    out.lengths[i] = v.norm();
    out.s_dir[i] = v / out.lengths[i];
  }
  for (int i = 0; i < 3; ++i) {
    const Geometry::T& t = g.t[i];
    out.t_arm[i] = r * t.d;
    Vector3d joint = p + out.t_arm[i];
    Vector3d r2 = t.c2 - t.pivot;
    Vector3d par = t.n * t.n.dot(r2);
    Vector3d e1 = r2 - par, e2 = t.n.cross(e1);
    Vector3d w = t.pivot + par - joint;
    double a_ = 2 * w.dot(e1), b_ = 2 * w.dot(e2), c_ = t.rod * t.rod - w.dot(w) - e1.dot(e1);
    double ratio = std::clamp(c_ / std::hypot(a_, b_), -1.0, 1.0);
    double th = std::atan2(b_, a_) + t.branch * std::acos(ratio);
    if (th > M_PI) th -= 2 * M_PI;
    if (th <= -M_PI) th += 2 * M_PI;
    out.c2[i] = t.pivot + rotate_about(t.n, r2, th);
    out.c1[i] = t.pivot + rotate_about(t.n, t.c1 - t.pivot, th);
    Vector3d vt = out.c1[i] - t.c0;
    out.lengths[3 + i] = vt.norm();
    out.t_dir[i] = vt / out.lengths[3 + i];
    out.rod_dir[i] = (joint - out.c2[i]) / t.rod;
  }
}

static void plain_jacobian(const Geometry& g, const double* x, const PlainLegs& lg, Eigen::Matrix<double, 6, 6>& j) {
  for (int i = 0; i < 3; ++i) {
    j.block<1, 3>(i, 0) = lg.s_dir[i].transpose();
    j.block<1, 3>(i, 3) = lg.s_arm[i].cross(lg.s_dir[i]).transpose();
  }
  for (int i = 0; i < 3; ++i) {
    const Geometry::T& t = g.t[i];
    Vector3d tan2 = t.n.cross(lg.c2[i] - t.pivot), tan1 = t.n.cross(lg.c1[i] - t.pivot);
    double scale = lg.t_dir[i].dot(tan1) / lg.rod_dir[i].dot(tan2);
    j.block<1, 3>(3 + i, 0) = (lg.rod_dir[i] * scale).transpose();
    j.block<1, 3>(3 + i, 3) = (lg.t_arm[i].cross(lg.rod_dir[i]) * scale).transpose();
  }
  double b = x[4], gm = x[5];
  Matrix3d e = Matrix3d::Zero();
  e(0, 0) = std::cos(gm) * std::cos(b);
  e(1, 0) = std::sin(gm) * std::cos(b);
  e(2, 0) = -std::sin(b);
  e(0, 1) = -std::sin(gm);
  e(1, 1) = std::cos(gm);
  e(2, 2) = 1.0;
  j.rightCols<3>() = (j.rightCols<3>() * e).eval();
}

// ---------------------------------------------------------------------------------------

int main(int argc, char** argv) {
  if (argc < 3) fail("usage: peers <dir> <repeats> [--smoke]");
  std::string dir = argv[1];
  int repeats = std::atoi(argv[2]);
  bool smoke = argc > 3 && std::string(argv[3]) == "--smoke";
  Model model = read_model(dir + "/model.txt");
  std::vector<State> states = read_states(dir + "/states.txt");
  Geometry geo = read_geometry(dir + "/geometry.txt");
  if (smoke) states.resize(std::min<size_t>(states.size(), 20));
  const size_t n = states.size();

  PinPeer pp(model);
  if (pp.nc() + 6 != pp.model.nv) fail("closures + actuators must equal the tree's dofs");
  pin::Data d(pp.model);
  // Closed-loop states: home first (slides at the actuator lengths, angles zero), then each
  // state from there.
  VectorXd q0 = pin::neutral(pp.model);
  for (int i = 0; i < 6; ++i) q0[pp.model.joints[pp.body_joint[model.actuators[i]]].idx_q()] = states[0].lengths[i];
  std::vector<FullState> full;
  for (const State& s : states) full.push_back(full_state(pp, d, s, q0));

  // Agreement first.
  double f_peak = 0, a_peak = 0, w_peak = 0;
  for (const State& s : states) {
    f_peak = std::max(f_peak, s.forces.cwiseAbs().maxCoeff());
    a_peak = std::max(a_peak, s.pdd.cwiseAbs().maxCoeff());
    w_peak = std::max(w_peak, s.dw.cwiseAbs().maxCoeff());
  }
  PinInverse pin_id(pp);
  PinForward pin_fd(pp);
  MjPeer mp(model, dir);
  MjInverse mj_id(mp);
  MjForward mj_fd(mp);
  double e_pin_id = 0, e_mj_id = 0, e_pin_fd = 0, e_mj_fd = 0, e_mj_fd0 = 0, e_ik = 0, e_j = 0, j_peak = 0, l_peak = 0;
  auto fd_err = [&](const Eigen::Matrix<double, 6, 1>& acc, const State& s) {
    if (!acc.allFinite()) return double(NAN);
    return std::max((acc.head<3>() - s.pdd).cwiseAbs().maxCoeff() / a_peak,
                    (acc.tail<3>() - s.dw).cwiseAbs().maxCoeff() / w_peak);
  };
  PlainLegs lg;
  Eigen::Matrix<double, 6, 6> jp;
  for (size_t k = 0; k < n; ++k) {
    const State& s = states[k];
    Eigen::Matrix<double, 6, 1> f_pin = pin_id.run(full[k]), f_mj = mj_id.run(full[k]);
    e_pin_id = worst(e_pin_id, f_pin.allFinite() ? (f_pin - s.forces).cwiseAbs().maxCoeff() / f_peak : NAN);
    e_mj_id = worst(e_mj_id, f_mj.allFinite() ? (f_mj - s.forces).cwiseAbs().maxCoeff() / f_peak : NAN);
    e_pin_fd = worst(e_pin_fd, fd_err(pin_fd.run(full[k], s.forces), s));
    e_mj_fd = worst(e_mj_fd, fd_err(mj_fd.run(full[k], s.forces), s));
    // MuJoCo at rest (rates zero) isolates the softness from the missing J̇·q̇ term.
    FullState rest = full[k];
    rest.v.setZero();
    Eigen::Matrix<double, 6, 1> acc_mj = mj_fd.run(rest, s.forces);
    Eigen::Matrix<double, 6, 1> acc_pin = pin_fd.run(rest, s.forces);
    e_mj_fd0 = worst(e_mj_fd0, std::max((acc_mj.head<3>() - acc_pin.head<3>()).cwiseAbs().maxCoeff() / a_peak,
                                            (acc_mj.tail<3>() - acc_pin.tail<3>()).cwiseAbs().maxCoeff() / w_peak));
    plain_legs(geo, s.pose.data(), lg);
    plain_jacobian(geo, s.pose.data(), lg, jp);
    l_peak = std::max(l_peak, s.lengths.cwiseAbs().maxCoeff());
    j_peak = std::max(j_peak, s.jac.cwiseAbs().maxCoeff());
    for (int i = 0; i < 6; ++i) e_ik = worst(e_ik, std::abs(lg.lengths[i] - s.lengths[i]));
    e_j = worst(e_j, jp.allFinite() ? (jp - s.jac).cwiseAbs().maxCoeff() : NAN);
  }
  e_ik /= l_peak;
  e_j /= j_peak;
  std::printf(
      "agreement (max |delta| / peak over %zu states): pinocchio ID %.2e, mujoco ID %.2e, pinocchio FD %.2e, "
      "mujoco FD %.2e (at rest, vs pinocchio: %.2e), plain IK %.2e, plain J %.2e\n",
      n, e_pin_id, e_mj_id, e_pin_fd, e_mj_fd, e_mj_fd0, e_ik, e_j);
  bool ok = e_pin_id < 1e-6 && e_mj_id < 1e-6 && e_pin_fd < 1e-6 && e_ik < 1e-12 && e_j < 1e-12;

  double t_pin_id = 0, t_mj_id = 0, t_pin_fd = 0, t_mj_fd = 0, t_ik = 0, t_ikj = 0;
  if (ok) {
    t_pin_id = time_ns(n, repeats, [&](size_t k) { g_sink = g_sink + pin_id.run(full[k])[0]; });
    t_mj_id = time_ns(n, repeats, [&](size_t k) { g_sink = g_sink + mj_id.run(full[k])[0]; });
    t_pin_fd = time_ns(n, repeats, [&](size_t k) { g_sink = g_sink + pin_fd.run(full[k], states[k].forces)[0]; });
    t_mj_fd = time_ns(n, repeats, [&](size_t k) { g_sink = g_sink + mj_fd.run(full[k], states[k].forces)[0]; });
    t_ik = time_ns(n, repeats, [&](size_t k) {
      plain_legs(geo, states[k].pose.data(), lg);
      g_sink = g_sink + lg.lengths[5];
    });
    t_ikj = time_ns(n, repeats, [&](size_t k) {
      plain_legs(geo, states[k].pose.data(), lg);
      plain_jacobian(geo, states[k].pose.data(), lg, jp);
      g_sink = g_sink + jp(5, 5);
    });
  }
  std::ofstream(dir + "/peers.json") << "{\"states\": " << n << ", \"repeats\": " << repeats
                                     << ", \"pinocchio_version\": \"" << PINOCCHIO_VERSION
                                     << "\", \"mujoco_version\": \"" << mj_versionString() << "\", \"nv\": "
                                     << pp.model.nv << ", \"pinocchio_id_ns\": " << t_pin_id
                                     << ", \"mujoco_id_ns\": " << t_mj_id << ", \"pinocchio_fd_ns\": " << t_pin_fd
                                     << ", \"mujoco_fd_ns\": " << t_mj_fd << ", \"plain_ik_ns\": " << t_ik
                                     << ", \"plain_ik_jacobian_ns\": " << t_ikj << ", \"pinocchio_id_rel\": "
                                     << e_pin_id << ", \"mujoco_id_rel\": " << e_mj_id
                                     << ", \"pinocchio_fd_rel\": " << e_pin_fd << ", \"mujoco_fd_rel\": " << e_mj_fd
                                     << ", \"mujoco_fd_rest_rel\": " << e_mj_fd0 << ", \"plain_ik_rel\": " << e_ik
                                     << ", \"plain_jacobian_rel\": " << e_j << "}\n";
  if (!ok) fail("a peer does not agree with the project (tolerances: dynamics 1e-6, IK/J 1e-12 of peak)");
  return 0;
}
