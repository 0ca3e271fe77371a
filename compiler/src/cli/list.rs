//! `dafc list`.

use anyhow::Result;
use dafc_models::zoo::{Settings, Variant, SGA_IMAGE_GUIDANCE_PARAMS};

pub fn run() -> Result<i32> {
    let s = Settings::default();
    println!(
        "{:16} {:9} {:6} {:>9} {:>12} {:>12}  settings",
        "variant", "backbone", "filter", "size rule", "params", "paper"
    );
    for v in Variant::all() {
        let settings = match v.filter {
            dafc_models::Filter::Sabf => format!(
                "sigma_s {} sigma_r {} dilation {}",
                s.sigma_s, s.sigma_r, s.dilation
            ),
            dafc_models::Filter::Dfn | dafc_models::Filter::Pac => {
                format!("kernel {} dilation {}", s.kernel_size, s.dilation)
            }
            dafc_models::Filter::Sga => "guidance from the image, ds 4".to_string(),
            dafc_models::Filter::None => String::new(),
        };
        println!(
            "{:16} {:9} {:6} {:>9} {:>12} {:>12}  max_disp {}{}{}",
            v.name(),
            v.backbone.name(),
            v.filter.name(),
            format!("x{}", v.size_multiple()),
            group(v.reference_param_count()),
            group(v.paper_param_count()),
            s.max_disp,
            if settings.is_empty() { "" } else { ", " },
            settings
        );
    }
    println!(
        "\nThe SGA variants count {} more parameters than the paper's Table 1: the image-guidance",
        group(SGA_IMAGE_GUIDANCE_PARAMS)
    );
    println!("branch (sga_costAgg.get_g_from_img), which the forward pass uses but the paper did not count.");
    Ok(0)
}

/// 42225778 → "42,225,778".
pub fn group(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}
