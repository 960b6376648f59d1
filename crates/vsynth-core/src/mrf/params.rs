//! Parameters of the belief-propagation solver and its result type.

/// Order in which nodes send their messages within one iteration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// Synchronous "flooding": every node sends from the previous iteration's
    /// messages (double-buffered), all nodes in parallel.
    Flooding,
    /// Colour-by-colour in place: nodes are greedily coloured so no edge joins two
    /// nodes of one colour (on 2D/3D grids: the red-black checkerboard); each
    /// colour sends in parallel using the messages the previous colours just sent.
    /// Usually converges about twice as fast as flooding.
    Coloured,
    /// Priority-based schedule of Komodakis & Tziritas (2007): a sequential
    /// forward pass in which the node with the most confident belief (fewest
    /// labels within `confidence` of its minimum belief) sends first and its
    /// neighbours' priorities are updated as messages arrive, then a backward pass
    /// in reverse visiting order. Sequential (no rayon), best for small or
    /// strongly ambiguous problems.
    Priority {
        /// Belief margin (energy units) defining a node's "plausible" labels.
        confidence: f32,
    },
}

/// How hard [`PruneParams`] prunes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PruneMode {
    /// Prune once, at `start_iteration`, by the belief threshold only.
    Conservative,
    /// Prune at every iteration from `start_iteration` on (label sets only
    /// shrink) and also cap each node to `max_labels` best labels.
    Aggressive,
}

/// Dynamic label pruning (Komodakis & Tziritas 2006/2007): drop labels whose
/// belief exceeds the node's minimum belief by more than `threshold`. Dropped
/// labels are no longer considered by messages or decoding, which makes later
/// iterations cheaper (message cost is `O(L_a · L_b)`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PruneParams {
    /// First iteration (0-based) after which pruning is applied.
    pub start_iteration: usize,
    /// Belief margin above the node minimum beyond which a label is dropped (energy units, > 0).
    pub threshold: f32,
    /// Never keep fewer than this many labels at a node (>= 1).
    pub min_labels: usize,
    /// In [`PruneMode::Aggressive`], keep at most this many labels per node (>= `min_labels`).
    pub max_labels: usize,
    /// Conservative (once) or aggressive (repeated + capped).
    pub mode: PruneMode,
}

impl Default for PruneParams {
    fn default() -> Self {
        Self {
            start_iteration: 3,
            threshold: 10.0,
            min_labels: 2,
            max_labels: usize::MAX,
            mode: PruneMode::Conservative,
        }
    }
}

/// Parameters of [`super::solve`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct BpParams {
    /// Maximum number of iterations (one iteration = every node sends once; >= 1).
    pub max_iterations: usize,
    /// Converged when the largest change of any normalised message is below this.
    pub tolerance: f32,
    /// Also converged when the decoded labelling is unchanged for this many
    /// consecutive iterations (0 disables this test).
    pub stable_iterations: usize,
    /// Message damping in `[0, 1)`: `m = (1 - damping) · m_new + damping · m_old`.
    /// Helps loopy graphs that oscillate; 0 = none.
    pub damping: f32,
    /// Message schedule.
    pub schedule: Schedule,
    /// Optional dynamic label pruning.
    pub pruning: Option<PruneParams>,
}

impl Default for BpParams {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            tolerance: 1e-4,
            stable_iterations: 8,
            damping: 0.0,
            schedule: Schedule::Coloured,
            pruning: None,
        }
    }
}

/// Result of [`super::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct BpSolution {
    /// One label index per node: the lowest-energy labelling decoded over all iterations.
    pub labels: Vec<usize>,
    /// Energy of `labels`.
    pub energy: f64,
    /// Iterations run.
    pub iterations: usize,
    /// True when a convergence test (tolerance or stable labels) was met before `max_iterations`.
    pub converged: bool,
    /// Labels still active per node at the end (equals the label counts without pruning).
    pub active_labels: Vec<usize>,
}
