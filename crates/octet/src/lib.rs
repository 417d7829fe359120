//! # octet — self-supporting octahedron–tetrahedron infill (Wang et al., Pacific Graphics 2023)
//!
//! The part's inside is filled with the octahedra and tetrahedra of the tetrahedral–octahedral
//! honeycomb stretched along z ([`lattice`], §3.1); each cell holds a cavity, the cell shrunk
//! by its wall ([`cavity`], §3.2), whose faces are all self-supporting when h/w ≥ tan α.
//! The printed solid ([`solid`]) is a [`geom::field::Field`] with a WGSL kernel. The wall
//! thicknesses follow the stress of a load case: hexahedral super elements aligned with the
//! lattice ([`superfem`], §4.3, eq. 15–16) on `fem`'s multigrid PCG with a per-voxel
//! stiffness scale, BESO on discrete levels with Table 1's five cases, then thin cells
//! merged into their parents ([`optimize`], §4.2, §4.4). [`infill::OctetInfill`] runs it all
//! for the slicer and writes `report.json`, `history.csv`, `history.png` ([`plot`]) and
//! `cells.json` (each output cell's shape, vertices, level, x and wall, [`cells`]; the
//! viewer's octet panel colours the model by it); [`overhang`] checks a printed mesh against
//! eq. 1 and 3.
//!
//! The wall bound T_min (eq. 17–18) is taken normal to the
//! cavity faces, not along the paper's axis (see [`cavity`]): every wall between two
//! cavities is at least T_min thick.

pub mod cavity;
pub mod cells;
pub mod infill;
pub mod lattice;
pub mod optimize;
pub mod overhang;
pub mod plot;
pub mod solid;
pub mod superfem;

/// Why an octet infill could not be made.
#[derive(Debug, thiserror::Error)]
pub enum OctetError {
    /// A target volume fraction outside (x_lo, 1].
    #[error(
        "the target volume fraction must lie in ({x_lo}, 1] (above the thinnest level), got {target}"
    )]
    Target {
        /// The target asked for.
        target: f64,
        /// The thinnest level's volume fraction.
        x_lo: f64,
    },
    /// A target below the least volume fraction the lattice prints with (every cell at its
    /// thinnest level, merged, none thinner than T_min).
    #[error(
        "the target volume fraction {target} is below {least:.3}, the least this lattice prints with at a minimum wall of {t_min} mm; raise the target, lower the minimum wall or enlarge the cells"
    )]
    Unreachable {
        /// The target asked for.
        target: f64,
        /// The least volume fraction.
        least: f64,
        /// The minimum wall, mm.
        t_min: f64,
    },
    /// Cells too flat to print without support (eq. 2).
    #[error(
        "h/w = {ratio:.3} is below tan α = {tan_alpha:.3} (eq. 2): the cells' faces would overhang; raise h or lower w"
    )]
    Aspect {
        /// h/w asked for.
        ratio: f64,
        /// tan α.
        tan_alpha: f64,
    },
    /// Another option out of its range.
    #[error("{what} must be {why}, got {value}")]
    Option {
        /// The option.
        what: &'static str,
        /// Its range.
        why: &'static str,
        /// The value given.
        value: f64,
    },
    /// The design would allocate more than its bound ([`geom::budget`]).
    #[error(transparent)]
    Budget(#[from] geom::budget::OverBudget),
    /// The load case does not apply to the part.
    #[error("the load case: {0}")]
    Loads(#[from] fem::loadcase::LoadCaseError),
    /// The super-element solve failed.
    #[error("the super-element solve: {0}")]
    Fem(fem::FemError),
    /// The judge's voxel FEM of a printed solid failed.
    #[error("the judge: {0}")]
    Judge(fem::judge::JudgeError),
    /// No cell lies in the part.
    #[error("the part holds no lattice cell (is it smaller than one cell?)")]
    Empty,
    /// The caller asked the design to stop ([`OctetOptions::cancel`](crate::infill::OctetOptions)).
    #[error("cancelled")]
    Cancelled,
}

/// A solve stopped by the design's cancel is the design's [`OctetError::Cancelled`].
impl From<fem::FemError> for OctetError {
    fn from(e: fem::FemError) -> OctetError {
        match e {
            fem::FemError::Cancelled => OctetError::Cancelled,
            e => OctetError::Fem(e),
        }
    }
}

/// So is the judge's.
impl From<fem::judge::JudgeError> for OctetError {
    fn from(e: fem::judge::JudgeError) -> OctetError {
        match e {
            fem::judge::JudgeError::Cancelled => OctetError::Cancelled,
            e => OctetError::Judge(e),
        }
    }
}
