//! Registration order of parameters.
//!
//! A PyTorch state_dict lists parameters in the order the modules were *registered* in
//! `__init__`, which is often not the order `forward` uses them (PSMNet-SGA registers
//! `sga_costAgg` after `classif3` but runs it before `dres0`). The builder declares parameters
//! as the forward pass meets them; a network then restores the registration order of each
//! module's children with [`Builder::reorder_params`].

use super::{join, BuildError, BuildResult, Builder};

impl Builder {
    /// A mark to pass to [`Builder::reorder_params`]: the parameters declared from now on.
    pub fn param_mark(&self) -> usize {
        self.param_len()
    }

    /// Stable-sort the parameters declared since `mark` by registration order: `children` are
    /// the child module (or parameter) names of module `prefix` in `__init__` order. Every
    /// parameter declared since `mark` must belong to one of them. Call it innermost first:
    /// the sort is stable, so a child's own order, restored earlier, is kept.
    pub fn reorder_params(
        &mut self,
        mark: usize,
        prefix: &str,
        children: &[&str],
    ) -> BuildResult<()> {
        let full: Vec<String> = children.iter().map(|c| join(prefix, c)).collect();
        let rank = |name: &str| {
            full.iter().position(|c| {
                name == c
                    || (name.starts_with(c.as_str()) && name.as_bytes().get(c.len()) == Some(&b'.'))
            })
        };
        let mut tail: Vec<_> = self.g.params.drain(mark..).collect();
        let mut keyed = Vec::with_capacity(tail.len());
        for p in tail.drain(..) {
            match rank(&p.name) {
                Some(r) => keyed.push((r, p)),
                None => {
                    return Err(BuildError::new(
                        prefix,
                        format!(
                            "parameter {} is not under any of the listed children {children:?}",
                            p.name
                        ),
                    ))
                }
            }
        }
        keyed.sort_by_key(|(r, _)| *r);
        self.g.params.extend(keyed.into_iter().map(|(_, p)| p));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::ParamRole;

    #[test]
    fn children_come_back_in_registration_order_and_strangers_are_an_error() {
        let mut b = Builder::new("t");
        let mark = b.param_mark();
        for n in [
            "m.feature.a",
            "m.conv_end.w",
            "m.feature.b",
            "m.conv_start.w",
            "m.conv_start_x.w",
        ] {
            b.unused_param(n, &[1], ParamRole::Weight);
        }
        b.reorder_params(
            mark,
            "m",
            &["conv_start", "conv_start_x", "feature", "conv_end"],
        )
        .unwrap();
        let names: Vec<&str> = b.graph().params.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "m.conv_start.w",
                "m.conv_start_x.w",
                "m.feature.a",
                "m.feature.b",
                "m.conv_end.w"
            ]
        );
        assert!(b.reorder_params(0, "m", &["feature"]).is_err());
    }
}
