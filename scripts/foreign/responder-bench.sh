#!/bin/sh
# How fast a Python SYNC responder can be in the foreign stage's VM (the measurement behind
# the note in scripts/stages/foreign.sh): a raw-socket responder, no python-canopen in the
# path, answers each SYNC on vcan0..vcan3 with 4 frames per bus; a raw-socket sender counts
# the rounds whose 16 answers all arrived within 0.8 of the period, at 100, 50 and 20 Hz.
# Run from the repository root on the host (after `scripts/test.sh foreign` made the venv):
#   VCAN_VM_BUSES=4 VCAN_VM_SMP=2 VCAN_VM_PYTHON=target/foreign-venv \
#   VCAN_VM_DIRS=scripts/foreign VCAN_VM_OUT=target/responder-bench \
#   scripts/vcan-vm.sh scripts/foreign/responder-bench.sh
cd /data/foreign || exit 1
for rate in 100 50 20; do
  python3 responder-bench.py r 4 8 $rate & r=$!
  sleep 3
  python3 responder-bench.py s 4 8 $rate
  kill $r 2>/dev/null; wait $r 2>/dev/null
done
