//! The blueprint embedded in every recording: laid out like the paper's
//! figures, so a recording opens ready to read.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, Tabs, TextDocumentView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use super::paths;

/// The map view (Figs. 2–6), the matching margin and angle, the timings, and
/// the matching event log; the ground truth and the scenario in tabs. It
/// opens following the latest step: scrub the `step` timeline to replay.
pub fn blueprint() -> Blueprint {
    let map = Spatial2DView::new("Map: level set, plans, sensed shore")
        .with_origin("/")
        .with_contents([
            "+ /world/**",
            &format!("- /{}", paths::MAP_TRUTH),
            &format!("- /{}", paths::MAP_PRIOR),
        ]);
    let truth = Spatial2DView::new("Truth vs prior")
        .with_origin("/")
        .with_contents([
            format!("+ /{}", paths::IMAGERY),
            format!("+ /{}", paths::MAP_PRIOR),
            format!("+ /{}", paths::MAP_TRUTH),
            format!("+ /{}", paths::VEHICLE_TRACK),
            format!("+ /{}", paths::START),
            format!("+ /{}", paths::GOAL),
        ]);
    let scenario =
        TextDocumentView::new("Scenario").with_origin(format!("/{}", paths::META_SCENARIO));
    let matching = TimeSeriesView::new("Matching condition").with_origin("/plots/matching");
    let timing = TimeSeriesView::new("Stage timings (ms)").with_origin("/plots/timing");
    let cost = TimeSeriesView::new("Cost of the applied plan").with_origin("/plots/cost");
    let log =
        TextLogView::new("Matching events").with_origin(format!("/{}", paths::EVENTS_MATCHING));
    let left = Tabs::new([map.into(), truth.into(), scenario.into()]);
    let right = Vertical::new([
        matching.into(),
        Tabs::new([timing.into(), cost.into()]).into(),
        log.into(),
    ])
    .with_row_shares([1.0, 1.0, 1.2]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([2.6, 1.0]))
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_timeline(paths::STEP)
                .with_play_state(rerun::blueprint::components::PlayState::Following),
        )
}
