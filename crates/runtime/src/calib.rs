//! Frame arithmetic of the platform sensor calibration. The sensor reports the pose of its
//! own frame S relative to S's pose with the platform at home (a displacement sensor zeroed
//! at home), as [x, y, z, roll, pitch, yaw] differences in base axes; the deployment gives
//! S relative to the platform frame P. Allocation-free.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use shaketable_kinematics::nalgebra::Vector3;
use shaketable_kinematics::pose::{angles_of, rotation_matrix};

/// Pose of S in the base frame from the pose of P (`rot`, `trans`: S in P).
pub fn platform_to_sensor(p: &[f64; 6], rot: &[f64; 3], trans: &[f64; 3]) -> [f64; 6] {
    let [x, y, z, a, b, c] = *p;
    let r_bp = rotation_matrix(a, b, c);
    let r_bs = r_bp * rotation_matrix(rot[0], rot[1], rot[2]);
    let p_bs = Vector3::new(x, y, z) + r_bp * Vector3::new(trans[0], trans[1], trans[2]);
    let g = angles_of(&r_bs);
    [p_bs.x, p_bs.y, p_bs.z, g.x, g.y, g.z]
}

/// Pose of P in the base frame from the pose of S.
pub(crate) fn sensor_to_platform(s: &[f64; 6], rot: &[f64; 3], trans: &[f64; 3]) -> [f64; 6] {
    let [x, y, z, a, b, c] = *s;
    let r_bs = rotation_matrix(a, b, c);
    let r_bp = r_bs * rotation_matrix(rot[0], rot[1], rot[2]).transpose();
    let p_bp = Vector3::new(x, y, z) - r_bp * Vector3::new(trans[0], trans[1], trans[2]);
    let g = angles_of(&r_bp);
    [p_bp.x, p_bp.y, p_bp.z, g.x, g.y, g.z]
}

/// Coordinate-wise `a + b`.
pub(crate) fn add(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    let mut o = *a;
    for (x, y) in o.iter_mut().zip(b.iter()) {
        *x += y;
    }
    o
}

/// Coordinate-wise `a − b`.
pub fn sub(a: &[f64; 6], b: &[f64; 6]) -> [f64; 6] {
    let mut o = *a;
    for (x, y) in o.iter_mut().zip(b.iter()) {
        *x -= y;
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_frame_round_trip() {
        let rot = [0.01, -0.02, 0.03];
        let trans = [0.2, -0.1, 0.15];
        let p = [0.01, -0.02, 2.56, 0.02, -0.01, 0.03];
        let s = platform_to_sensor(&p, &rot, &trans);
        let back = sensor_to_platform(&s, &rot, &trans);
        for (a, b) in p.iter().zip(back.iter()) {
            assert!((a - b).abs() < 1e-12, "{p:?} {back:?}");
        }
    }
}
