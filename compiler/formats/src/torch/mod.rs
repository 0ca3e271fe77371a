//! PyTorch checkpoints, read without Python and without running anything they contain.
//!
//! - [`zip_format`]: `torch.save` since 1.6 (a zip archive, whatever the file is called);
//! - [`legacy_format`]: the older stream of pickles (`_use_new_zipfile_serialization=False`);
//! - [`pickle`]: the restricted unpickler both use, with its allow-list in [`globals`];
//! - [`checkpoint`]: where the state_dict sits in the saved object;
//! - [`tensor`]: a storage view turned into the tensor's own values.
//!
//! Tell the formats apart by their bytes with [`crate::state_dict::detect`], or just call
//! [`crate::state_dict::load`].

pub mod checkpoint;
pub mod globals;
pub mod legacy_format;
pub mod pickle;
pub mod tensor;
pub mod zip_format;
