//! Strict readers and writers for the files dafc handles.
//!
//! Every reader checks the sizes a file claims against the bytes it actually has before it
//! allocates anything, and returns a [`FormatError`] that names the file and the problem.
//! None of them panics on bad bytes.
//!
//! - [`npy`]: NumPy arrays; [`pfm`]: PFM disparity images;
//! - [`safetensors`]: safetensors weights (read and write);
//! - [`torch`]: PyTorch checkpoints (zip and legacy), through a restricted unpickler;
//! - [`state_dict`]: the [`StateDict`] they all produce, and [`load`], which picks the reader
//!   from the file's bytes.
//!
//! ```no_run
//! // a .pth / .pt / .tar checkpoint (zip or legacy) or a .safetensors file, by content
//! let sd = dafc_formats::load("checkpoints/gcnet_none.tar")?; // `module.` already stripped
//! for (name, entry) in sd.iter() {
//!     println!("{name}: {} {:?}", entry.dtype, entry.shape);
//! }
//! let w = sd.get("convbn0.0.weight").and_then(|e| e.data.as_f32());
//! # let _ = w;
//! # Ok::<(), dafc_formats::FormatError>(())
//! ```

pub mod dtype;
pub mod error;
pub mod npy;
pub mod pfm;
pub mod safetensors;
pub mod state_dict;
pub mod torch;

pub use dtype::{Dtype, TensorData};
pub use error::FormatError;
pub use state_dict::{load, Entry, FileKind, StateDict};
