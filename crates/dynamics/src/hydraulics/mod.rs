//! Hydraulic actuator model (placeholder while the rigid-body part lands).
