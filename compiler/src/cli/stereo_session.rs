//! A stereo model loaded once and run on image pairs: `dafc run` runs one pair through it,
//! `dafc eval` a whole list.

use super::image::Rgb;
use super::run::{check_size_rule, size_rule};
use super::stereo;
use crate::onnx::read;
use anyhow::{anyhow, bail, Result};
use dafc_ops::Dim;
use dafc_runtime::{Backend, Session, SessionOptions};
use onnx_protobuf::ModelProto;
use std::path::Path;
use std::time::Instant;

pub struct StereoSession {
    session: Session,
    model: ModelProto,
    label: String,
    /// the graph's two inputs, left then right
    names: [String; 2],
    /// H and W of a fixed-size model (None: symbolic, padded by its size rule)
    fixed: Option<(usize, usize)>,
}

/// One pair's disparity, cropped back to the images' size.
pub struct Disparity {
    pub height: usize,
    pub width: usize,
    pub values: Vec<f32>,
    /// the size the images were padded to for the model
    pub input: (usize, usize),
    /// the model run alone, without the preprocessing
    pub seconds: f64,
}

impl StereoSession {
    /// Load `path` (already read as `bytes`) as a stereo model: two inputs, left and right.
    pub fn load(path: &Path, bytes: &[u8], opts: SessionOptions) -> Result<Self> {
        let label = path.display().to_string();
        let model = read::parse(bytes, &label)?;
        let session = Session::from_bytes(bytes, &label, opts)?;
        let names: Vec<String> = session.inputs().iter().map(|i| i.name.clone()).collect();
        let names: [String; 2] = names.try_into().map_err(|n: Vec<String>| {
            anyhow!(
                "{label}: a stereo model has two inputs (left, right), this one has {}",
                n.len()
            )
        })?;
        let shape = session
            .inputs()
            .first()
            .and_then(|i| i.shape.clone())
            .unwrap_or_default();
        let fixed = match (shape.get(2), shape.get(3)) {
            (Some(Dim::Known(h)), Some(Dim::Known(w))) => Some((*h, *w)),
            _ => None,
        };
        Ok(StereoSession {
            session,
            model,
            label,
            names,
            fixed,
        })
    }

    pub fn backend(&self) -> Backend {
        self.session.backend()
    }

    /// The size the model takes an `ih × iw` pair at: its own for a fixed-size model (the
    /// images must fit), else the next size its size rule allows.
    pub fn input_size(&self, ih: usize, iw: usize) -> Result<(usize, usize)> {
        match self.fixed {
            Some((h, w)) if ih > h || iw > w => bail!(
                "the images are {ih}x{iw} but {} takes {h}x{w}: export it at a larger size or with --dynamic",
                self.label
            ),
            Some(hw) => Ok(hw),
            None => {
                let (m, min) = size_rule(&self.model);
                Ok(stereo::padded_size(ih, iw, m, min))
            }
        }
    }

    /// The disparity of the left image of a pair (same size, checked by the caller).
    pub fn infer(&mut self, l: &Rgb, r: &Rgb) -> Result<Disparity> {
        let (h, w) = self.input_size(l.height, l.width)?;
        let inputs = vec![
            (
                self.names[0].clone(),
                vec![1, 3, h, w],
                stereo::prepare(l, h, w),
            ),
            (
                self.names[1].clone(),
                vec![1, 3, h, w],
                stereo::prepare(r, h, w),
            ),
        ];
        check_size_rule(&self.model, &self.label, &inputs)?;
        let t = Instant::now();
        let outs = self.session.run(inputs)?;
        let seconds = t.elapsed().as_secs_f64();
        let (_, oshape, disp) = outs
            .into_iter()
            .next()
            .ok_or_else(|| anyhow!("the model returned nothing"))?;
        let (oh, ow) = match oshape.as_slice() {
            [1, oh, ow] | [1, 1, oh, ow] => (*oh, *ow),
            other => bail!("the model's output has shape {other:?}, expected [1,H,W]"),
        };
        if (oh, ow) != (h, w) {
            bail!("the model's output is {oh}x{ow}, its input {h}x{w}");
        }
        Ok(Disparity {
            height: l.height,
            width: l.width,
            values: stereo::crop(&disp, h, w, l.height, l.width),
            input: (h, w),
            seconds,
        })
    }
}

/// Read a stereo pair; both images must have one size.
pub fn read_pair(left: &Path, right: &Path) -> Result<(Rgb, Rgb)> {
    let l = super::image::read_rgb(left)?;
    let r = super::image::read_rgb(right)?;
    if (l.height, l.width) != (r.height, r.width) {
        bail!(
            "left image {} is {}x{}, right image {} is {}x{}: a stereo pair must have one size",
            left.display(),
            l.height,
            l.width,
            right.display(),
            r.height,
            r.width
        );
    }
    Ok((l, r))
}
