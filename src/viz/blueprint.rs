//! The blueprint embedded in every recording: laid out like the paper's
//! figures, so a recording opens ready to read.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView, Tabs, TextDocumentView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use crate::paths;

/// The map view (Figs. 2–6), the matching margin and angle, the timings, and
/// the matching event log; the ground truth and the scenario in tabs. It
/// opens following the latest step: scrub the `step` timeline to replay.
pub fn blueprint() -> Blueprint {
    // The value layers (`world/values/**`: Q, q, the belief masses) are in
    // the map view and visible, drawn under the imagery: the map looks as
    // the pictures draw it, and hovering lists the values under the pointer
    // (hide `world/imagery` to see them colormapped).
    let map = Spatial2DView::new("Map: level set, plans, sensed shore")
        .with_origin("/")
        .with_contents([
            "+ /world/**",
            &format!("- /{}", paths::MAP_TRUTH),
            &format!("- /{}", paths::MAP_UNSEEN),
            &format!("- /{}", paths::MAP_PRIOR),
        ]);
    let truth = Spatial2DView::new("Truth vs prior")
        .with_origin("/")
        .with_contents([
            format!("+ /{}", paths::IMAGERY),
            format!("+ /{}", paths::MAP_PRIOR),
            format!("+ /{}", paths::MAP_TRUTH),
            format!("+ /{}", paths::MAP_UNSEEN),
            format!("+ /{}", paths::VEHICLE_TRACK),
            format!("+ /{}", paths::START),
            format!("+ /{}", paths::GOAL),
        ]);
    let scenario =
        TextDocumentView::new("Scenario").with_origin(format!("/{}", paths::META_SCENARIO));
    let margin = TimeSeriesView::new("Matching margin (≥ 0 passes)")
        .with_origin(format!("/{}", paths::MATCHING_MARGIN));
    let angle = TimeSeriesView::new("Angle between -grad Q and travel at T (deg)")
        .with_origin(format!("/{}", paths::MATCHING_ANGLE));
    let timing = TimeSeriesView::new("Stage timings (ms)").with_origin("/plots/timing");
    let cost = TimeSeriesView::new("Cost of the applied plan").with_origin("/plots/cost");
    let log = TextLogView::new("Events").with_origin("/events");
    // The map is about 2.8:1 (east × north), so it gets the full width on
    // top, with the plots and the event log in a row below it.
    let top = Tabs::new([map.into(), truth.into(), scenario.into()]);
    let bottom = Horizontal::new([
        Tabs::new([margin.into(), angle.into()]).into(),
        Tabs::new([timing.into(), cost.into()]).into(),
        log.into(),
    ])
    .with_column_shares([1.0, 1.0, 1.4]);
    Blueprint::new(Vertical::new([top.into(), bottom.into()]).with_row_shares([2.2, 1.0]))
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_state(PanelState::Collapsed)
                .with_timeline(paths::STEP)
                .with_play_state(rerun::blueprint::components::PlayState::Following),
        )
}
