//! Estimators: the Padé delay model (16–18), the delay observer (19–20) and the IEAOB
//! (13, 21–23).

pub mod delay_observer;
pub mod ieaob;
pub mod kalman;
pub mod pade;
