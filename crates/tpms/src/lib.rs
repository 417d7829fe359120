//! # tpms — TPMS injection channels
//!
//! A channel inside a part along a graded triply periodic surface, to be printed hollow and
//! injected with resin (Yan et al., "Strong 3D Printing by TPMS Injection", the paper in
//! `../shared/papers/tpms-injection.txt`; equation and section numbers are its own).
//!
//! Built:
//! - [`field`]: the graded field of eq. 1 and 5 (Schwarz P, gyroid, diamond; period, γ and
//!   width on a design grid) in its solid, sheet, channel and print forms, with its WGSL
//!   kernel (`shaders/tpms.wgsl`) and CPU twin; bores ([`field::Hole`]) through the print
//!   into the channel.
//! - [`design`]: the initial period of eq. 2 from the solid part's von Mises stress (`fem`),
//!   the uniform initial width W₀ and the judge of a design (`fem::judge`: PLA print, epoxy
//!   channel, each material's stress on its own).
//! - [`masks`]: the smoothing masks of eq. 3 (Gaussians of σ = 0.25·P about zero-set nodes).
//! - [`connect`]: the channel's components and their repair (§4.1.3, eq. 4).
//! - [`support`]: the walls' overhangs and the self-support correction (§4.1.4, eq. 6).
//! - [`medial`]: the width bound of eq. 8–9, w̄ = 2·min(dis(p, MA⁺), dis(p, MA⁻)).
//! - [`optimize`]: the steps of Algorithm 1 — widths (§4.2.1: +δ where the neighbourhood
//!   exceeds χ, up to w̄ − T_wall) and periods (eq. 10).
//! - [`injection`]: the entry holes at the least visible surface, the injection orientation
//!   and the air vents at the channel's maxima with the 40° shaking cone (§4.3).
//! - [`overhang`]: the self-supporting check of §4.1.4 on an output mesh.
//! - [`infill`]: all of it as the slicer's `--infill tpms` (the loop of Algorithm 1), with
//!   `report.json`, `history.csv`, `history.png` ([`plot`]) and `stress.json` (the output's
//!   judged von Mises stress off the supports and loads per design voxel, in `foam::field`'s
//!   grid format).
//!
//! The uniform Schwarz P field of the slicer's `--infill schwarz-p` lives in
//! [`geom::field::SchwarzP`] and is re-exported here.

pub mod connect;
pub mod design;
pub mod field;
pub mod infill;
pub mod injection;
pub mod masks;
pub mod medial;
pub mod optimize;
pub mod overhang;
pub mod plot;
pub mod support;

pub use field::{Design, Form, Surface, TpmsField};
pub use geom::field::SchwarzP;
pub use infill::{TpmsInfill, TpmsOptions, TpmsReport};

/// Why a TPMS channel could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TpmsError {
    /// The load case holds nothing.
    #[error("the load case has no supports: the part would float freely")]
    NoSupports,
    /// The load case pushes on nothing.
    #[error("the load case has no loads (and no gravity)")]
    NoLoads,
    /// The part has no volume at the FEM's resolution.
    #[error("the part has no volume at the FEM's resolution (no voxel centre inside it)")]
    Empty,
    /// The load case does not fit the part (a region that selects nothing, a bad component).
    #[error("{0}")]
    Loads(#[from] fem::loadcase::LoadCaseError),
    /// The FEM refused or failed (e.g. the supports leave the part free to move).
    #[error("the FEM: {0}")]
    Fem(fem::FemError),
    /// The judge of the injected part ([`fem::judge`]) refused or failed.
    #[error("the judge: {0}")]
    Judge(fem::judge::JudgeError),
    /// The design would allocate more than its bound ([`geom::budget`]).
    #[error(transparent)]
    Budget(#[from] geom::budget::OverBudget),
    /// The caller asked the design to stop ([`TpmsOptions::cancel`](crate::TpmsOptions)).
    #[error("cancelled")]
    Cancelled,
    /// An option is out of range.
    #[error("{what} must be {why}, got {value}")]
    Option {
        /// Which option.
        what: &'static str,
        /// What it must be.
        why: &'static str,
        /// What it was.
        value: f64,
    },
}

/// A solve stopped by the design's cancel is the design's [`TpmsError::Cancelled`].
impl From<fem::FemError> for TpmsError {
    fn from(e: fem::FemError) -> TpmsError {
        match e {
            fem::FemError::Cancelled => TpmsError::Cancelled,
            e => TpmsError::Fem(e),
        }
    }
}

/// A judge stopped by the design's cancel is the design's [`TpmsError::Cancelled`].
impl From<fem::judge::JudgeError> for TpmsError {
    fn from(e: fem::judge::JudgeError) -> TpmsError {
        match e {
            fem::judge::JudgeError::Cancelled => TpmsError::Cancelled,
            e => TpmsError::Judge(e),
        }
    }
}
