# Smoke check of the peer benchmark (issue #17 item 1, benches/peers/run.sh --smoke): builds
# the C++ peers from the pip wheels' headers and libraries (Pinocchio, MuJoCo) and the
# project's `peers` binary, and checks on 20 states that Pinocchio and MuJoCo give the
# project's actuator forces to 1e-6 of peak, Pinocchio its forward dynamics to 1e-6, and the
# NumPy and plain compiled IK/Jacobian its lengths and Jacobians to 1e-12. No figure from
# it means anything (2 repeats); the benchmark itself runs on demand. Not in the CI list:
# `scripts/test.sh peers` runs it alone.
stage_peers() {
  command -v g++ >/dev/null || { apt-get update -qq && apt-get install -y -qq --no-install-recommends g++ >/dev/null; }
  python3 -c 'import mujoco, pinocchio, numpy' 2>/dev/null || python3 -m pip install -q mujoco pin numpy
  python3 -m pip show -q cmeel-eigen >/dev/null 2>&1 || python3 -m pip install -q cmeel-eigen
  benches/peers/run.sh --smoke
}
