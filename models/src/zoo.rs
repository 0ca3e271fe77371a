//! The 19 DAFStereoNets variants: which backbone, which filter, which settings, and how to build
//! each one's eval graph.

use crate::builder::{BuildError, BuildResult, Builder};
use crate::ir::{Dim, Graph, Symbol};
use crate::{backbones, Dim as D};
use std::fmt;

/// The four backbones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Backbone {
    DispNetC,
    GCNet,
    PSMNet,
    GANet,
}

/// The content-adaptive filter inserted on the cost volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Filter {
    None,
    /// Segmentation-aware bilateral filter (the reference's "embed" variants).
    Sabf,
    /// Dynamic local filter.
    Dfn,
    /// Pixel-adaptive convolution.
    Pac,
    /// Semi-global aggregation (the DAF-SGA block); GANet already has its own.
    Sga,
}

/// One of the 19 variants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Variant {
    pub backbone: Backbone,
    pub filter: Filter,
}

impl Backbone {
    pub const ALL: [Backbone; 4] = [
        Backbone::DispNetC,
        Backbone::GCNet,
        Backbone::PSMNet,
        Backbone::GANet,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Backbone::DispNetC => "dispnetc",
            Backbone::GCNet => "gcnet",
            Backbone::PSMNet => "psmnet",
            Backbone::GANet => "ganet",
        }
    }
}

impl Filter {
    pub const ALL: [Filter; 5] = [
        Filter::None,
        Filter::Sabf,
        Filter::Dfn,
        Filter::Pac,
        Filter::Sga,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Filter::None => "none",
            Filter::Sabf => "sabf",
            Filter::Dfn => "dfn",
            Filter::Pac => "pac",
            Filter::Sga => "sga",
        }
    }
}

impl Variant {
    /// All 19, backbone-major (there is no `ganet-sga`: GANet contains SGA and LGA).
    pub fn all() -> Vec<Variant> {
        Backbone::ALL
            .iter()
            .flat_map(|&backbone| {
                Filter::ALL
                    .iter()
                    .map(move |&filter| Variant { backbone, filter })
            })
            .filter(|v| !(v.backbone == Backbone::GANet && v.filter == Filter::Sga))
            .collect()
    }

    /// The CLI name: `psmnet`, `psmnet-sga`, ...
    pub fn name(&self) -> String {
        match self.filter {
            Filter::None => self.backbone.name().to_string(),
            f => format!("{}-{}", self.backbone.name(), f.name()),
        }
    }

    /// The name of the reference fixtures and key files: `psmnet_none`, `psmnet_sga`, ...
    pub fn fixture_name(&self) -> String {
        format!("{}_{}", self.backbone.name(), self.filter.name())
    }

    /// Parse `psmnet-sga`, `psmnet_sga`, `psmnet`, `psmnet_none` (case-insensitive).
    pub fn parse(s: &str) -> Result<Variant, String> {
        let t = s.trim().to_ascii_lowercase().replace('_', "-");
        let t = t.strip_suffix("-none").unwrap_or(&t).to_string();
        Variant::all()
            .into_iter()
            .find(|v| v.name() == t)
            .ok_or_else(|| {
                let names: Vec<String> = Variant::all().iter().map(|v| v.name()).collect();
                format!("unknown variant '{s}' (known: {})", names.join(", "))
            })
    }

    /// Modules (parameter-name prefixes) that an fp16 export keeps in float32 by default.
    ///
    /// Chosen by measurement on the fixture networks (fp16 storage, fp32 compute, mean drift
    /// from float32 in px, onnxruntime): psmnet-sga rounds to 0.105 px with everything in fp16,
    /// 0.12 with only `sga_costAgg` rounded, 0.055 with only `dres*`/`classif*`, 0.032 with only
    /// `feature_extraction`; gcnet-sga 0.058, and 0.026 with `sga_costAgg` kept. Every other
    /// variant stays within 0.05 px fully in fp16 (the issue-7 target).
    pub fn fp16_keep_fp32(&self) -> &'static [&'static str] {
        match (self.backbone, self.filter) {
            (Backbone::PSMNet, Filter::Sga) => &["sga_costAgg", "dres", "classif"],
            (Backbone::GCNet, Filter::Sga) => &["sga_costAgg"],
            _ => &[],
        }
    }

    /// Input H and W must be multiples of this (ops.md Q18, reference README §7).
    pub fn size_multiple(&self) -> usize {
        match (self.backbone, self.filter) {
            (Backbone::GANet, _) => 48,
            (Backbone::PSMNet, f) if f != Filter::Sga => 16,
            _ => 64,
        }
    }

    /// Smallest input H and W the network accepts (PSMNet's SPP needs H/4, W/4 ≥ 64).
    pub fn min_size(&self) -> usize {
        match self.backbone {
            Backbone::PSMNet => 256,
            _ => self.size_multiple(),
        }
    }

    /// `sum(p.numel() for p in model.parameters())` of the reference (`param_counts.json`).
    pub fn reference_param_count(&self) -> usize {
        use Backbone::*;
        use Filter::*;
        match (self.backbone, self.filter) {
            (DispNetC, None) => 42_225_778,
            (DispNetC, Sabf) => 44_002_482,
            (DispNetC, Dfn) => 42_561_452,
            (DispNetC, Pac) => 42_283_426,
            (DispNetC, Sga) => 47_239_460,
            (PSMNet, None) => 5_224_768,
            (PSMNet, Sabf) => 7_001_472,
            (PSMNet, Dfn) => 5_560_442,
            (PSMNet, Pac) => 5_327_232,
            (PSMNet, Sga) => 10_347_440,
            (GANet, None) => 6_580_112,
            (GANet, Sabf) => 8_356_816,
            (GANet, Dfn) => 6_915_786,
            (GANet, Pac) => 6_682_576,
            (GANet, Sga) => 0,
            (GCNet, None) => 2_845_409,
            (GCNet, Sabf) => 4_622_113,
            (GCNet, Dfn) => 3_181_083,
            (GCNet, Pac) => 2_947_873,
            (GCNet, Sga) => 7_968_081,
        }
    }

    /// The paper's Table 1 count: the SGA variants' image-guidance branch
    /// (`sga_costAgg.get_g_from_img`, 2,051,600 parameters) was left out there.
    pub fn paper_param_count(&self) -> usize {
        let n = self.reference_param_count();
        if self.filter == Filter::Sga {
            n - SGA_IMAGE_GUIDANCE_PARAMS
        } else {
            n
        }
    }
}

/// Parameters of the DAF-SGA image-guidance branch, which the paper's Table 1 does not count.
pub const SGA_IMAGE_GUIDANCE_PARAMS: usize = 2_051_600;

impl fmt::Display for Variant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// The settings a user can choose; the defaults are those of the paper's k5-d2 experiments.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub max_disp: usize,
    /// SABF spatial sigma (0.5 → 5×5 window) and range sigma.
    pub sigma_s: f32,
    pub sigma_r: f32,
    /// Kernel size of DFN and PAC.
    pub kernel_size: usize,
    /// Dilation of SABF, DFN and PAC.
    pub dilation: usize,
    /// Input size: known, or symbolic for a `--dynamic` export.
    pub batch: Dim,
    pub height: Dim,
    pub width: Dim,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_disp: 192,
            sigma_s: 0.5,
            sigma_r: 0.1,
            kernel_size: 5,
            dilation: 2,
            batch: Dim::Known(1),
            height: Dim::Known(256),
            width: Dim::Known(512),
        }
    }
}

impl Settings {
    /// Fixed input size `h × w`.
    pub fn with_size(mut self, h: usize, w: usize) -> Self {
        self.height = Dim::Known(h);
        self.width = Dim::Known(w);
        self
    }

    /// Symbolic N, H and W (checked against the size rule at run time).
    pub fn dynamic(mut self) -> Self {
        self.batch = D::sym(Symbol::N);
        self.height = D::sym(Symbol::H);
        self.width = D::sym(Symbol::W);
        self
    }

    /// Check the settings against what variant `v` accepts.
    pub fn validate(&self, v: Variant) -> BuildResult<()> {
        let err = |p: String| Err(BuildError::new(v.name(), p));
        let m = v.size_multiple();
        for (what, d) in [("height", self.height), ("width", self.width)] {
            if let Some(n) = d.known() {
                if n % m != 0 || n < v.min_size() {
                    return err(format!(
                        "input {what} {n} is not allowed: {} needs a multiple of {m}, at least {}",
                        v.name(),
                        v.min_size()
                    ));
                }
            }
        }
        let dmul = match v.backbone {
            Backbone::GANet => 3,
            _ => 4,
        };
        if self.max_disp == 0 || !self.max_disp.is_multiple_of(dmul) {
            return err(format!(
                "max disparity {} is not allowed: {} needs a positive multiple of {dmul}",
                self.max_disp,
                v.name()
            ));
        }
        if self.kernel_size.is_multiple_of(2) || self.kernel_size == 0 {
            return err(format!(
                "kernel size {} is not allowed: must be odd",
                self.kernel_size
            ));
        }
        if self.dilation == 0 {
            return err("dilation 0 is not allowed".to_string());
        }
        if !(self.sigma_s > 0.0 && self.sigma_r > 0.0) {
            return err(format!(
                "sigma_s {} and sigma_r {} must be > 0",
                self.sigma_s, self.sigma_r
            ));
        }
        Ok(())
    }
}

/// Build the eval graph of `v`: inputs `left`, `right` [N,3,H,W], output `disparity` [N,H,W].
pub fn build(v: Variant, s: &Settings) -> BuildResult<Graph> {
    s.validate(v)?;
    let mut b = Builder::new(&v.name());
    let shape = vec![s.batch, Dim::Known(3), s.height, s.width];
    let left = b.input("left", shape.clone());
    let right = b.input("right", shape);
    let disp = match v.backbone {
        Backbone::DispNetC => backbones::dispnetc::build(&mut b, left, right, v.filter, s)?,
        Backbone::GCNet => backbones::gcnet::build(&mut b, left, right, v.filter, s)?,
        Backbone::PSMNet => backbones::psmnet::build(&mut b, left, right, v.filter, s)?,
        Backbone::GANet => backbones::ganet::build(&mut b, left, right, v.filter, s)?,
    };
    b.output(disp, "disparity");
    b.metadata("dafc.variant", v.name());
    b.metadata("dafc.max_disparity", s.max_disp);
    b.metadata("dafc.size_multiple", v.size_multiple());
    b.metadata("dafc.min_size", v.min_size());
    if matches!(v.filter, Filter::Sabf) {
        b.metadata("dafc.sabf.sigma_s", s.sigma_s);
        b.metadata("dafc.sabf.sigma_r", s.sigma_r);
    }
    if matches!(v.filter, Filter::Sabf | Filter::Dfn | Filter::Pac) {
        b.metadata("dafc.filter.dilation", s.dilation);
    }
    if matches!(v.filter, Filter::Dfn | Filter::Pac) {
        b.metadata("dafc.filter.kernel_size", s.kernel_size);
    }
    Ok(b.finish())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every variant builds at a fixed size that keeps its size rule and with symbolic sizes, and
    /// returns a full-resolution `[N,H,W]` disparity (backbone files add their own facts).
    #[test]
    fn every_variant_builds_fixed_and_dynamic_with_a_full_size_output() {
        for v in Variant::all() {
            let side = v.min_size() + v.size_multiple();
            for s in [
                Settings::default().with_size(v.min_size(), side),
                Settings::default().dynamic(),
            ] {
                let g = build(v, &s).unwrap_or_else(|e| panic!("{v}: {e}"));
                assert_eq!(
                    g.value(g.outputs[0]).shape,
                    vec![s.batch, s.height, s.width],
                    "{v}"
                );
            }
        }
    }

    #[test]
    fn settings_outside_the_size_rule_are_refused_with_the_rule() {
        let v = Variant::parse("ganet").unwrap();
        let e = build(v, &Settings::default().with_size(100, 192))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("input height 100") && e.contains("multiple of 48"),
            "{e}"
        );
    }
}
