//! Barometer, the paper's (10): `b = p_tb_w.z + b0` (m), with `b0` the
//! offset state (it also absorbs the target's height and the air pressure's
//! slow drift). Jacobian: `∂b/∂δp_z = 1`, `∂b/∂δb0 = 1`. No singular case.

use nalgebra::SVector;

use crate::state::{idx, ErrJac, NominalState};

/// Predicted altitude, m.
pub fn predict(x: &NominalState) -> f64 {
    x.p_tb_w.z + x.b0
}

/// Innovation and Jacobian of a barometric altitude (m).
pub fn innovation(x: &NominalState, altitude: f64) -> (SVector<f64, 1>, ErrJac<1>) {
    let mut h = ErrJac::<1>::zeros();
    h[(0, idx::POS + 2)] = 1.0;
    h[(0, idx::BARO_OFFSET)] = 1.0;
    (SVector::<f64, 1>::new(altitude - predict(x)), h)
}
