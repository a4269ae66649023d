//! rrtqx: end-to-end tests live in tests/.
