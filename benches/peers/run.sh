#!/usr/bin/env bash
# The peer benchmark of issue #17 in one command: the project's kernels against Pinocchio and
# MuJoCo (closed-chain inverse and forward dynamics) and against the NumPy reference and a
# plain compiled port of it (IK, IK + Jacobian), on one core, agreement checked first.
#
#   benches/peers/run.sh [--smoke] [--table FILE] [--states N] [--repeats R] [--out DIR]
#
# Needs: g++ (or $CXX), python3 with `pip install mujoco pin cmeel-eigen numpy` (the wheels
# carry the C/C++ headers and libraries this script compiles against). --smoke: 20 states,
# 2 repeats, agreement and a build check only (under a minute once built). On demand, not CI.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
table="$root/configs/reference-table.toml"
states=1000
repeats=30
target="${CARGO_TARGET_DIR:-$root/target}"
out=""
smoke=""
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) smoke=--smoke; states=20; repeats=2 ;;
    --table) table=$(realpath "$2"); shift ;;
    --states) states="$2"; shift ;;
    --repeats) repeats="$2"; shift ;;
    --out) out="$2"; shift ;;
    *) echo "run.sh: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$out" ] || out="$target/peers${smoke:+-smoke}"
mkdir -p "$out" "$target/peers-cpp"

# The wheels' headers and libraries.
mj=$(python3 -c 'import mujoco, os; print(os.path.dirname(mujoco.__file__))') \
  || { echo "run.sh: pip install mujoco" >&2; exit 2; }
site=$(dirname "$mj")
cmeel="$site/cmeel.prefix"
[ -f "$cmeel/include/pinocchio/config.hpp" ] || { echo "run.sh: pip install pin (libpinocchio)" >&2; exit 2; }
[ -f "$cmeel/include/eigen3/Eigen/Dense" ] || { echo "run.sh: pip install cmeel-eigen" >&2; exit 2; }
mjlib=$(ls "$mj"/libmujoco.so* | head -n 1)

# The C++ peers: Pinocchio header-only (no explicit template instantiation, so every
# algorithm is compiled here with these flags), MuJoCo through its C API.
cxx="${CXX:-g++}"
bin="$target/peers-cpp/peers"
if [ ! -x "$bin" ] || [ "$root/benches/peers/peers.cpp" -nt "$bin" ]; then
  echo "building $bin (Pinocchio headers: a few minutes)" >&2
  "$cxx" -std=c++17 -O3 -DNDEBUG -Wno-deprecated-declarations \
    -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
    -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
    -I"$cmeel/include" -I"$cmeel/include/eigen3" -I"$mj/include" \
    "$root/benches/peers/peers.cpp" -o "$bin" \
    -L"$mj" -l:"$(basename "$mjlib")" -Wl,-rpath,"$mj"
fi

# The project's kernels (release profile) and the model and states for the peers.
(cd "$root" && cargo build --release --quiet -p shaketable-benches --bin peers)
proj="$target/release/peers"

# One core: the last one, every program in turn (NumPy single-threaded too).
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
pin=()
if command -v taskset > /dev/null; then pin=(taskset -c "$(($(nproc) - 1))"); fi
"${pin[@]}" "$proj" --table "$table" --out "$out" --states "$states" --repeats "$repeats" > /dev/null
"${pin[@]}" "$bin" "$out" "$repeats" $smoke
batch=100000
[ -n "$smoke" ] && batch=1000
"${pin[@]}" python3 "$root/benches/peers/numpy_ik.py" "$out" "$table" "$repeats" --batch "$batch"
python3 "$root/benches/peers/report.py" "$out"
