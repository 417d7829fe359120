//! tpms
