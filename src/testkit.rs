//! Fixtures shared by the unit tests of every module (test builds only).
//!
//! Like a dev-dependency, this module may use any layer: the riverine
//! fixture is built by the scenario layer and the simulation, so the unit
//! tests of the core see exactly what a run sees.

use crate::grid::{ClassGrid, Grid, Pos};
use crate::levelset::LevelSet;
use crate::planner::CostInputs;

/// What the cost (3) reads — the running-cost grid q, the level set Q and
/// the goal — owned, so a test can keep it and borrow
/// [`CostField::inputs`] as often as it likes.
pub struct CostField {
    /// Running cost per cell.
    pub q: ClassGrid,
    /// The level set Q.
    pub level_set: LevelSet,
    /// The goal.
    pub goal: Pos,
    /// Goal radius, m.
    pub goal_radius: f64,
    /// q outside the grid.
    pub q_outside: f64,
}

impl CostField {
    /// Open water of `rows × cols` 1 m cells (q = 0, unit slowness, so Q is
    /// the distance to `goal`), goal radius 10 m, q = 10⁶ off the map.
    pub fn open_water(rows: usize, cols: usize, goal: Pos) -> Self {
        let slow = Grid::new(rows, cols, 1.0, 1.0);
        Self {
            q: ClassGrid::new(rows, cols, 1.0, 0.0),
            level_set: LevelSet::compute(&slow, goal),
            goal,
            goal_radius: 10.0,
            q_outside: 1e6,
        }
    }

    /// The riverine scenario at its start: its prior map's q, the initial
    /// Q and its goal, as [`crate::sim::Simulation::cost_inputs`] gives them.
    pub fn riverine() -> Self {
        let scenario = crate::config::Scenario::builtin("riverine").unwrap();
        let sim = scenario
            .simulation(scenario.load_assets().unwrap())
            .unwrap();
        let c = sim.cost_inputs();
        Self {
            q: c.q.clone(),
            level_set: c.level_set.clone(),
            goal: c.goal,
            goal_radius: c.goal_radius,
            q_outside: c.q_outside,
        }
    }

    /// The inputs of the cost.
    pub fn inputs(&self) -> CostInputs<'_> {
        CostInputs {
            q: &self.q,
            level_set: &self.level_set,
            goal: self.goal,
            goal_radius: self.goal_radius,
            q_outside: self.q_outside,
        }
    }
}
