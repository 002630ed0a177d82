//! The run on the Earth: for a georeferenced map (a GeoTIFF), the vehicle,
//! its track and the plans are also logged as latitude/longitude under
//! `geo/` (`GeoPoints`, `GeoLineStrings`), shown by a Map view on
//! OpenStreetMap tiles. Plain maps log nothing here.

use rerun::blueprint::MapView;
use rerun::components::{GeoLineString, Radius};
use rerun::datatypes::DVec2D;

use super::{color, RerunObserver};
use crate::geo::GeoRef;
use crate::grid::Pos;
use crate::paths;
use crate::planner::Sample;
use crate::sim::Simulation;

/// The Map view of a georeferenced run's blueprint.
pub fn map_view() -> MapView {
    MapView::new("Map on OpenStreetMap: track, vehicle, plans")
        .with_origin(format!("/{}", paths::GEO))
        .with_map_provider(rerun::blueprint::components::MapProvider::OpenStreetMap)
}

fn line(geo: &GeoRef, pts: impl Iterator<Item = Pos>) -> GeoLineString {
    GeoLineString(pts.map(|p| DVec2D::from(geo.latlon(p))).collect())
}

impl RerunObserver {
    fn geo(&self) -> Option<GeoRef> {
        self.scenery.geo.clone()
    }

    /// Start and goal, once.
    pub(super) fn log_geo_scenery(&mut self, sim: &Simulation) {
        let Some(g) = self.geo() else { return };
        let m = &sim.setup().mission;
        self.log_static(
            paths::GEO_START_GOAL,
            &rerun::GeoPoints::from_lat_lon([g.latlon(m.start), g.latlon(m.goal)])
                .with_colors([color::START, color::GOAL])
                .with_radii([Radius::new_ui_points(6.0)]),
        );
    }

    /// The vehicle and the track so far.
    pub(super) fn log_geo_vehicle(&mut self, sim: &Simulation) {
        let Some(g) = self.geo() else { return };
        let p = sim.state().position();
        self.log(
            paths::GEO_VEHICLE,
            &rerun::GeoPoints::from_lat_lon([g.latlon(p)])
                .with_colors([color::VEHICLE])
                .with_radii([Radius::new_ui_points(5.0)]),
        );
        let track = line(&g, sim.track().iter().map(|s| s.x.position()));
        self.log(
            paths::GEO_TRACK,
            &rerun::GeoLineStrings::from_lat_lon([track])
                .with_colors([color::TRACK])
                .with_radii([Radius::new_ui_points(2.0)]),
        );
    }

    /// A plan from `from` through `samples` at `path`.
    pub(super) fn log_geo_plan(&mut self, path: &str, from: Pos, samples: &[Sample], rgb: [u8; 3]) {
        let Some(g) = self.geo() else { return };
        let pts = std::iter::once(from).chain(samples.iter().map(|s| s.x.position()));
        self.log(
            path,
            &rerun::GeoLineStrings::from_lat_lon([line(&g, pts)])
                .with_colors([rgb])
                .with_radii([Radius::new_ui_points(1.5)]),
        );
    }
}
