//! Real-kernel tests of `shaketable-canbus` live in `tests/vcan.rs`; this library is empty.
//!
//! `scripts/test.sh canbus` builds them with the `vcan-tests` feature and runs them in a qemu
//! VM with Debian's kernel and `vcan0`/`vcan1` (`scripts/vcan-vm.sh` is cargo's runner).
