//! The radar simulator for one building: what is drawn once per building (the unit's gain
//! and noise floor, the clutter) with what is computed per frame (the patches and their
//! ghosts).

use crate::clutter::Clutter;
use crate::config::FmcwConfig;
use crate::sim::{self, Scatterer, SimParams};
use crate::variation::UnitVariation;
use gradeflow_scene::{Building, Snapshot};

/// The radar as simulated in one building.
#[derive(Debug, Clone)]
pub struct BuildingRadar {
    variation: UnitVariation,
    params: SimParams,
    clutter: Clutter,
}

impl BuildingRadar {
    /// The radar in `building`, whose nominal gain and noise are `nominal`'s.
    pub fn new(building: &Building, nominal: &SimParams) -> BuildingRadar {
        let variation = UnitVariation::draw(building.seed);
        BuildingRadar {
            variation,
            params: variation.apply(nominal),
            clutter: Clutter::generate(building),
        }
    }

    /// The parameters with this building's gain and noise floor: pass its `noise` to
    /// [`sim::Synthesizer::synthesize`].
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// How this building's gain and noise floor differ from the nominal.
    pub fn variation(&self) -> UnitVariation {
        self.variation
    }

    /// The building's clutter.
    pub fn clutter(&self) -> &Clutter {
        &self.clutter
    }

    /// Everything the radar receives from `scene` (a snapshot of this building): the
    /// surfaces, their ghosts and the clutter.
    pub fn scatterers(&self, scene: &Snapshot, cfg: &FmcwConfig) -> Vec<Scatterer> {
        let mut out = sim::scatterers(scene, cfg, &self.params);
        out.extend(self.clutter.scatterers(scene, cfg, &self.params));
        out
    }
}
