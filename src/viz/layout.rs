//! A small blueprint writer for what the SDK's `Blueprint` builder cannot
//! say in rerun 0.36.3: the visual bounds of a 2-D view (the figures open
//! zoomed onto their moment). It logs the same blueprint archetypes the SDK
//! builder does (`viewport`, `container/<id>`, `view/<id>`,
//! `view/<id>/ViewContents`, `view/<id>/VisualBounds2D`, the panels) into a
//! blueprint store and sends it, activated, with the recording.

use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, PanelBlueprint, TimePanelBlueprint, ViewBlueprint, ViewContents,
    ViewportBlueprint, VisualBounds2D,
};
use rerun::external::re_sdk_types::blueprint::components::{
    ContainerKind, IncludedContent, PanelState, PlayState, QueryExpression, RootContainer,
    RowShare, TimelineName, ViewClass,
};
use rerun::external::re_sdk_types::datatypes::{Float32, Range1D, Range2D};
use rerun::{RecordingStream, RecordingStreamResult};

/// A view to lay out.
#[derive(Clone, Debug)]
pub struct ViewSpec {
    /// `"2D"`, `"TextLog"`, `"TimeSeries"`, …
    pub class: &'static str,
    /// Title.
    pub name: String,
    /// Space origin.
    pub origin: String,
    /// Query expressions (`+ /world/**`, …).
    pub contents: Vec<String>,
    /// For 2-D views: the visible x (min, max) and y (min, max) range.
    pub bounds: Option<([f64; 2], [f64; 2])>,
}

/// Sends a blueprint made of `views` stacked vertically with `shares`,
/// the side panels collapsed and the time panel collapsed on `timeline`,
/// following the latest data.
pub fn send_vertical(
    rec: &RecordingStream,
    views: &[ViewSpec],
    shares: &[f32],
    timeline: &str,
) -> RecordingStreamResult<()> {
    let app = rec
        .store_info()
        .map(|i| i.application_id().clone())
        .unwrap_or_else(|| "rhplan".into());
    let (bp, storage) = rerun::RecordingStreamBuilder::new(app)
        .blueprint()
        .memory()?;
    bp.set_time_sequence("blueprint", 0);

    let mut children = Vec::new();
    for v in views {
        let path = format!("view/{}", uuid_like(&v.name));
        bp.log(
            format!("{path}/ViewContents"),
            &ViewContents::new(
                v.contents
                    .iter()
                    .map(|q| QueryExpression(q.as_str().into())),
            ),
        )?;
        bp.log(
            path.as_str(),
            &ViewBlueprint::new(ViewClass(v.class.into()))
                .with_display_name(v.name.as_str())
                .with_space_origin(v.origin.as_str()),
        )?;
        if let Some((x, y)) = v.bounds {
            let range = Range2D {
                x_range: Range1D(x),
                y_range: Range1D(y),
            };
            bp.log(
                format!("{path}/VisualBounds2D"),
                &VisualBounds2D::new(range),
            )?;
        }
        children.push(IncludedContent(path.as_str().into()));
    }
    let root = uuid_like("root container");
    bp.log(
        format!("container/{root}"),
        &ContainerBlueprint::new(ContainerKind::Vertical)
            .with_contents(children)
            .with_row_shares(shares.iter().map(|&s| RowShare(Float32(s)))),
    )?;
    bp.log(
        "viewport",
        &ViewportBlueprint::new().with_root_container(RootContainer(root_uuid(&root))),
    )?;
    for panel in ["blueprint_panel", "selection_panel"] {
        bp.log(
            panel,
            &PanelBlueprint::new().with_state(PanelState::Collapsed),
        )?;
    }
    bp.log(
        "time_panel",
        &TimePanelBlueprint::new()
            .with_state(PanelState::Collapsed)
            .with_timeline(TimelineName(timeline.into()))
            .with_play_state(PlayState::Following),
    )?;
    bp.flush_blocking().ok();
    let msgs = storage.take();
    let Some(id) = msgs.first().map(|m| m.store_id().clone()) else {
        return Ok(());
    };
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id: id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

/// A stable UUID-shaped id derived from a name (blueprint paths use UUIDs;
/// stable ones keep the recordings reproducible).
fn uuid_like(name: &str) -> String {
    let mut h: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
    for b in name.bytes() {
        h ^= b as u128;
        h = h.wrapping_mul(0x0000_0000_0100_0000_0000_0000_0000_013B);
    }
    let s = format!("{h:032x}");
    format!(
        "{}-{}-4{}-8{}-{}",
        &s[0..8],
        &s[8..12],
        &s[13..16],
        &s[17..20],
        &s[20..32]
    )
}

fn root_uuid(s: &str) -> rerun::external::re_sdk_types::datatypes::Uuid {
    let hex: String = s.chars().filter(|c| *c != '-').collect();
    let mut bytes = [0u8; 16];
    for (i, b) in bytes.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap_or(0);
    }
    rerun::external::re_sdk_types::datatypes::Uuid { bytes }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_stable_uuid_shaped_and_distinct() {
        let a = uuid_like("map");
        assert_eq!(a, uuid_like("map"));
        assert_ne!(a, uuid_like("events"));
        assert_eq!(a.len(), 36);
        assert_eq!(a.matches('-').count(), 4);
        let u = root_uuid(&a);
        let back: String = u.bytes.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(back, a.replace('-', ""));
    }
}
