//! Registration of a thermal frame onto an RGB frame beyond the feature path: the dense
//! (similarity-driven) registration of cross-modal pairs, and the rig model of a flight.

pub mod dense;
pub mod flight_evidence;
pub mod rig;
