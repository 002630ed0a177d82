//! The blueprint embedded in every recording: laid out like the paper's
//! figures, so a recording opens ready to read.

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    BarChartView, Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView,
    StateTimelineView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use crate::paths;

/// The map view (Figs. 2–6), the matching margin and angle, the timings, and
/// the matching event log; the ground truth and the scenario in tabs. It
/// opens following the latest step: scrub the `step` timeline to replay.
pub fn blueprint() -> Blueprint {
    blueprint_for(false)
}

/// The run blueprint; `geo`: the map is georeferenced, and a Map view of
/// `geo/**` on OpenStreetMap tiles follows the map view's tab.
pub fn blueprint_for(geo: bool) -> Blueprint {
    // The map view holds the pictures (tiles with an overview under them,
    // `viz::pictures`) and the plans; the value layers (`world/values/**`:
    // Q, q, the belief masses) are in a view of their own, "Values", where
    // hovering lists them under the pointer. In the map view, Rerun 0.36.3
    // drew them over the pictures of a map of several tiles whatever their
    // draw order, and even transparent they blanked level-set tiles of a
    // 50 M-cell map (`viz::grids`).
    let map = Spatial2DView::new("Map: level set, plans, sensed shore")
        .with_origin("/")
        .with_contents([
            "+ /world/**",
            &format!("- /{}/**", paths::VALUES),
            &format!("- /{}/**", paths::MAP_TRUTH),
            &format!("- /{}/**", paths::MAP_UNSEEN),
            &format!("- /{}/**", paths::MAP_PRIOR),
        ]);
    let truth = Spatial2DView::new("Truth vs prior")
        .with_origin("/")
        .with_contents([
            format!("+ /{}/**", paths::IMAGERY),
            format!("+ /{}/**", paths::MAP_PRIOR),
            format!("+ /{}/**", paths::MAP_TRUTH),
            format!("+ /{}/**", paths::MAP_UNSEEN),
            format!("+ /{}", paths::VEHICLE_TRACK),
            format!("+ /{}", paths::START),
            format!("+ /{}", paths::GOAL),
        ]);
    let values = Spatial2DView::new("Values: Q, q, belief masses (hover)")
        .with_origin("/")
        .with_contents([
            format!("+ /{}/**", paths::VALUES),
            format!("+ /{}", paths::VEHICLE_TRACK),
            format!("+ /{}", paths::START),
            format!("+ /{}", paths::GOAL),
        ]);
    let scenario =
        TextDocumentView::new("Scenario").with_origin(format!("/{}", paths::META_SCENARIO));
    let margin = TimeSeriesView::new(
        "Matching margin, signed log: applied (line), attempts (dots), ≥ 0 passes",
    )
    .with_origin("/plots/matching")
    .with_contents([
        format!("+ /{}", paths::MATCHING_SYMLOG_MARGIN),
        format!("+ /{}", paths::MATCHING_SYMLOG_ATTEMPTS),
        format!("+ /{}", paths::MATCHING_ZERO),
    ]);
    let raw_margin = TimeSeriesView::new("Matching margin (m/s): applied (line), attempts (dots)")
        .with_origin("/plots/matching")
        .with_contents([
            format!("+ /{}", paths::MATCHING_MARGIN),
            format!("+ /{}", paths::MATCHING_ATTEMPTS),
            format!("+ /{}", paths::MATCHING_ZERO),
        ]);
    let stall = TimeSeriesView::new("Stall rule: fall of Q at the trajectory end vs threshold")
        .with_origin("/plots/stall");
    let path_band = TimeSeriesView::new("Global path in the near-land band (m), per level set")
        .with_origin("/plots/global_path");
    let watchdog =
        TimeSeriesView::new("No progress? Fall of Q at the vehicle over 10 steps vs threshold")
            .with_origin("/plots/watchdog");
    let angle = TimeSeriesView::new("Angle between -grad Q and travel at T (deg)")
        .with_origin(format!("/{}", paths::MATCHING_ANGLE));
    let timing = TimeSeriesView::new("Stage timings (ms)").with_origin("/plots/timing");
    let cost = TimeSeriesView::new("Cost of the applied plan").with_origin("/plots/cost");
    let window = |path: &str, name: &str| {
        BarChartView::new(name)
            .with_origin(format!("/{path}"))
            .into()
    };
    let inequality = Tabs::new([
        window(
            paths::INEQUALITY_MARGIN,
            "(6) margin -grad W·ẋ - q over [T-δ, T]",
        ),
        window(
            paths::INEQUALITY_RATE,
            "(6) right side -grad W·ẋ over [T-δ, T]",
        ),
        window(paths::INEQUALITY_Q, "(6) left side q over [T-δ, T]"),
        window(paths::INEQUALITY_Q_PLAN, "q along the applied plan"),
        angle.into(),
        timing.into(),
    ]);
    let state = StateTimelineView::new("Matching outcome per step").with_origin("/state");
    let log = TextLogView::new("Events").with_origin("/events");
    // The map is about 2.8:1 (east × north), so it gets the full width on
    // top, with the state lane, then the plots and the event log in a row
    // below it: the margin, the stall quantity and the cost side by side.
    let mut tabs = vec![map.into()];
    if geo {
        tabs.push(super::geo::map_view().into());
    }
    tabs.extend([values.into(), truth.into(), scenario.into()]);
    let top = Tabs::new(tabs);
    let bottom = Horizontal::new([
        Tabs::new([margin.into(), raw_margin.into()]).into(),
        Tabs::new([watchdog.into(), stall.into(), path_band.into()]).into(),
        cost.into(),
        inequality.into(),
        log.into(),
    ])
    .with_column_shares([1.0, 0.8, 0.8, 1.0, 1.6]);
    with_run_panels(Blueprint::new(
        Vertical::new([top.into(), state.into(), bottom.into()]).with_row_shares([2.2, 0.45, 1.0]),
    ))
}

/// The panels every run blueprint has: the side panels collapsed, the
/// time panel collapsed on the `step` timeline, following the latest data.
pub fn with_run_panels(bp: Blueprint) -> Blueprint {
    bp.with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_state(PanelState::Collapsed)
                .with_timeline(paths::STEP)
                .with_play_state(rerun::blueprint::components::PlayState::Following),
        )
}
