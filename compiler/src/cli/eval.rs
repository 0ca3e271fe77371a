//! `dafc eval`: a stereo model over many pairs, loaded once. The pairs come from a list file
//! (`LEFT RIGHT [GT]` per line, Middlebury-style folders) or from the matching file names of
//! two folders (KITTI's `image_2`, `image_3`, `disp_occ_0`). Every file is checked before the
//! model loads; each pair's errors are printed as it finishes, then those of all pairs
//! together, pooled over their pixels as KITTI's devkit counts them.

use super::args::{DispFormatArg, EvalArgs};
use super::disparity::{self, DispFormat, Errors};
use super::run::session_options;
use super::stereo_session::{self, Disparity, StereoSession};
use crate::onnx::read;
use anyhow::{bail, Context, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One pair to run, and the name its disparity map is written under.
#[derive(Debug, Clone, PartialEq)]
struct Pair {
    left: PathBuf,
    right: PathBuf,
    gt: Option<PathBuf>,
    name: String,
    /// where it came from, for errors: `LIST line N` or the left image
    origin: String,
}

pub fn run(a: EvalArgs) -> Result<i32> {
    let pairs = match (&a.pairs, &a.left_dir, &a.right_dir) {
        (Some(list), _, _) => {
            let text = std::fs::read_to_string(list)
                .with_context(|| format!("cannot read the pair list {}", list.display()))?;
            parse_list(&text, list)?
        }
        (None, Some(l), Some(r)) => from_dirs(l, r, a.gt_dir.as_deref())?,
        _ => bail!("give --pairs LIST, or --left-dir and --right-dir"),
    };
    check_files(&pairs)?;
    let format = match a.format {
        DispFormatArg::Png => DispFormat::Kitti,
        DispFormatArg::Pfm => DispFormat::Pfm,
        DispFormatArg::Npy => DispFormat::Npy,
    };
    if let Some(dir) = &a.output_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut csv = match &a.csv {
        Some(path) => Some(Csv::create(path)?),
        None => None,
    };
    let bytes = read::read_bytes(&a.model)?;
    let opts = session_options(&a.session);
    let mut s = StereoSession::load(&a.model, &bytes, opts)?;
    let (mut scored, mut times) = (Vec::new(), Vec::new());
    let t0 = Instant::now();
    for (i, p) in pairs.iter().enumerate() {
        let (l, r) =
            stereo_session::read_pair(&p.left, &p.right).with_context(|| p.origin.clone())?;
        let gt = match &p.gt {
            Some(g) => Some(
                disparity::read_ground_truth_for(g, &p.left, l.height, l.width)
                    .with_context(|| p.origin.clone())?,
            ),
            None => None,
        };
        let d = s.infer(&l, &r).with_context(|| p.origin.clone())?;
        times.push(d.seconds);
        if let Some(dir) = &a.output_dir {
            let out = dir.join(format!("{}.{}", p.name, format.extension()));
            format.write(&out, d.height, d.width, &d.values)?;
        }
        let e = gt.as_ref().map(|gt| disparity::errors(&d.values, gt));
        if let Some(c) = &mut csv {
            c.row(p, &d, e.as_ref())?;
        }
        let score = match e {
            Some(e) => {
                scored.push(e);
                e.summary()
            }
            None => "(no ground truth)".to_string(),
        };
        println!(
            "[{}/{}] {} {}x{} in {:.3} s {score}",
            i + 1,
            pairs.len(),
            p.name,
            d.height,
            d.width,
            d.seconds
        );
    }
    if let Some(dir) = &a.output_dir {
        println!(
            "wrote {} disparity maps (.{}) to {}",
            pairs.len(),
            format.extension(),
            dir.display()
        );
    }
    // the first run of a session (and of a new size) includes its warm-up: the rate per pair
    // is given without it
    let per_pair = match times.as_slice() {
        [only] => format!("{only:.3} s for the pair (with the session's warm-up)"),
        [first, rest @ ..] => format!(
            "the first {first:.3} s (with the session's warm-up), then {:.3} s per pair",
            rest.iter().sum::<f64>() / rest.len() as f64
        ),
        [] => String::new(),
    };
    println!(
        "{} pairs in {:.3} s: inference {:.3} s, {per_pair} ({:?})",
        pairs.len(),
        t0.elapsed().as_secs_f64(),
        times.iter().sum::<f64>(),
        s.backend()
    );
    if !scored.is_empty() {
        println!(
            "the {} of {} pairs with a ground truth, pooled {}",
            scored.len(),
            pairs.len(),
            Errors::pooled(&scored).summary()
        );
    }
    Ok(0)
}

/// The `--csv` table, one row per pair, flushed as each pair finishes (a long run that stops
/// keeps its rows).
struct Csv {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

impl Csv {
    const HEADER: &'static str = "name,left,right,gt,height,width,input_height,input_width,seconds,valid,epe,bad1,bad2,bad3,d1";

    fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("--csv {}: cannot create it", path.display()))?;
        let mut c = Csv {
            path: path.to_path_buf(),
            file: std::io::BufWriter::new(file),
        };
        c.line(Self::HEADER)?;
        Ok(c)
    }

    fn row(&mut self, p: &Pair, d: &Disparity, e: Option<&Errors>) -> Result<()> {
        let path = |f: &Path| quote(&f.display().to_string());
        let figures = match e {
            Some(e) => format!(
                "{},{},{},{},{},{}",
                e.valid, e.epe, e.bad[0], e.bad[1], e.bad[2], e.d1
            ),
            None => ",,,,,".to_string(),
        };
        let line = format!(
            "{},{},{},{},{},{},{},{},{},{figures}",
            quote(&p.name),
            path(&p.left),
            path(&p.right),
            p.gt.as_deref().map(path).unwrap_or_default(),
            d.height,
            d.width,
            d.input.0,
            d.input.1,
            d.seconds
        );
        self.line(&line)
    }

    fn line(&mut self, line: &str) -> Result<()> {
        use std::io::Write;
        writeln!(self.file, "{line}")
            .and_then(|_| self.file.flush())
            .with_context(|| format!("--csv {}: cannot write it", self.path.display()))
    }
}

/// A CSV field: quoted (quotes doubled) when it holds a comma, a quote or a line break.
fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The pairs of a list file: `LEFT RIGHT [GT]` per line, relative to the list's folder; blank
/// lines and `#` comments skipped. Output names are the left images' file stems, or, where a
/// stem repeats (Middlebury's `Scene/im0.png`), their paths in the list with `_` for `/`.
fn parse_list(text: &str, list: &Path) -> Result<Vec<Pair>> {
    let base = list.parent().unwrap_or(Path::new(""));
    let mut pairs = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let origin = format!("{} line {}", list.display(), n + 1);
        let fields: Vec<&str> = line.split_whitespace().collect();
        if !(2..=3).contains(&fields.len()) {
            bail!(
                "{origin}: expected LEFT RIGHT [GT], found {} field(s): {line:?}",
                fields.len()
            );
        }
        pairs.push(Pair {
            left: base.join(fields[0]),
            right: base.join(fields[1]),
            gt: fields.get(2).map(|g| base.join(g)),
            name: fields[0].to_string(),
            origin,
        });
    }
    if pairs.is_empty() {
        bail!("the pair list {} holds no pair", list.display());
    }
    name_outputs(&mut pairs);
    Ok(pairs)
}

/// Every `.png` of `left` with the file of the same name in `right` (and `gt`).
fn from_dirs(left: &Path, right: &Path, gt: Option<&Path>) -> Result<Vec<Pair>> {
    let entries = std::fs::read_dir(left)
        .with_context(|| format!("--left-dir {}: cannot list it", left.display()))?;
    let mut names = Vec::new();
    for e in entries {
        let e = e.with_context(|| format!("--left-dir {}", left.display()))?;
        let name = e.file_name();
        let png = Path::new(&name)
            .extension()
            .is_some_and(|x| x.eq_ignore_ascii_case("png"));
        if png && e.path().is_file() {
            names.push(name);
        }
    }
    if names.is_empty() {
        bail!("--left-dir {}: no .png image in it", left.display());
    }
    names.sort();
    let mut pairs: Vec<Pair> = names
        .into_iter()
        .map(|n| Pair {
            left: left.join(&n),
            right: right.join(&n),
            gt: gt.map(|g| g.join(&n)),
            origin: left.join(&n).display().to_string(),
            name: n.to_string_lossy().into_owned(),
        })
        .collect();
    name_outputs(&mut pairs);
    Ok(pairs)
}

/// `name` holds the left image's path as given; make it the file stem, or the path with `_`
/// for the separators where stems repeat.
fn name_outputs(pairs: &mut [Pair]) {
    let stem = |p: &str| {
        Path::new(p)
            .file_stem()
            .map_or_else(|| p.to_string(), |s| s.to_string_lossy().into_owned())
    };
    let mut count: HashMap<String, usize> = HashMap::new();
    for p in pairs.iter() {
        *count.entry(stem(&p.name)).or_default() += 1;
    }
    for p in pairs.iter_mut() {
        let s = stem(&p.name);
        p.name = if count[&s] == 1 {
            s
        } else {
            let no_ext = Path::new(&p.name).with_extension("");
            no_ext
                .to_string_lossy()
                .trim_start_matches(['.', '/', '\\'])
                .replace(['/', '\\'], "_")
        };
    }
}

/// Every image and ground truth exists, every ground truth has a known format, and no two
/// pairs write the same output: checked before the model loads.
fn check_files(pairs: &[Pair]) -> Result<()> {
    let mut seen: HashMap<&str, &str> = HashMap::new();
    for p in pairs {
        for (what, f) in [
            ("left image", Some(&p.left)),
            ("right image", Some(&p.right)),
        ]
        .into_iter()
        .chain([("ground truth", p.gt.as_ref())])
        {
            if let Some(f) = f {
                if !f.is_file() {
                    bail!("{}: the {what} {} does not exist", p.origin, f.display());
                }
            }
        }
        if let Some(g) = &p.gt {
            DispFormat::of(g, "ground truth").with_context(|| p.origin.clone())?;
        }
        if let Some(first) = seen.insert(&p.name, &p.origin) {
            bail!(
                "{} and {first} would both write the disparity map {:?}",
                p.origin,
                p.name
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn list_lines_become_pairs_relative_to_the_list() {
        let text = "# Middlebury\nMotorcycle/im0.png Motorcycle/im1.png Motorcycle/disp0GT.pfm\n\n  Piano/im0.png Piano/im1.png  # no gt\n";
        let p = parse_list(text, Path::new("/data/mb/list.txt")).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].left, PathBuf::from("/data/mb/Motorcycle/im0.png"));
        assert_eq!(
            p[0].gt,
            Some(PathBuf::from("/data/mb/Motorcycle/disp0GT.pfm"))
        );
        assert_eq!(p[1].right, PathBuf::from("/data/mb/Piano/im1.png"));
        assert_eq!(p[1].gt, None);
        // the stems repeat: the paths name the outputs
        assert_eq!(
            (p[0].name.as_str(), p[1].name.as_str()),
            ("Motorcycle_im0", "Piano_im0")
        );
        assert_eq!(p[1].origin, "/data/mb/list.txt line 4");
    }

    #[test]
    fn unique_stems_name_the_outputs() {
        let p = parse_list(
            "a/000000_10.png b/000000_10.png\na/000001_10.png b/000001_10.png",
            Path::new("l.txt"),
        )
        .unwrap();
        assert_eq!(
            (p[0].name.as_str(), p[1].name.as_str()),
            ("000000_10", "000001_10")
        );
    }

    #[test]
    fn bad_lists_are_refused_with_the_line() {
        let e = parse_list("a.png b.png\nonly.png\n", Path::new("l.txt")).unwrap_err();
        assert!(
            e.to_string()
                .contains("l.txt line 2: expected LEFT RIGHT [GT], found 1 field"),
            "{e}"
        );
        let e = parse_list("a b c d", Path::new("l.txt")).unwrap_err();
        assert!(e.to_string().contains("found 4 field(s)"), "{e}");
        let e = parse_list("# nothing\n\n", Path::new("l.txt")).unwrap_err();
        assert!(e.to_string().contains("holds no pair"), "{e}");
    }

    #[test]
    fn csv_fields_are_quoted_when_they_must_be() {
        assert_eq!(quote("a/b.png"), "a/b.png");
        assert_eq!(quote("a,b.png"), "\"a,b.png\"");
        assert_eq!(quote("say \"x\""), "\"say \"\"x\"\"\"");
    }

    #[test]
    fn pooled_errors_weigh_every_pixel_alike() {
        let a = disparity::errors(&[1.0, 2.0, 10.0, 0.0], &[1.0, 2.0, 3.0, f32::INFINITY]);
        let b = disparity::errors(&[5.0], &[1.0]);
        let p = Errors::pooled(&[a, b]);
        // 4 pixels with a value: errors 0, 0, 7, 4
        assert_eq!(p.valid, 4);
        assert!((p.epe - 11.0 / 4.0).abs() < 1e-12);
        assert!((p.bad[2] - 0.5).abs() < 1e-12);
        assert!((p.d1 - 0.5).abs() < 1e-12);
        assert!(Errors::pooled(&[]).epe.is_nan());
    }
}
