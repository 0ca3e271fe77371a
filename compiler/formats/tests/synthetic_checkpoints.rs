//! Hand-built checkpoints exercise what the two real files do not: other dtypes, strided
//! views, Parameters, the other state_dict keys, legacy storage views.

mod common;
use common::*;
use dafc_formats::state_dict::{load_bytes, FileKind};
use dafc_formats::{Dtype, TensorData};

#[test]
fn zip_checkpoint_with_views_parameters_and_other_dtypes() {
    // {'epoch': 3, 'model_state_dict': OrderedDict(...), 'best': 0.5}, _metadata set by BUILD
    let mut p = Pickler::new();
    p.op(b'}')
        .mark()
        .str("epoch")
        .int(3)
        .str("model_state_dict");
    p.ordered_dict().mark();
    p.str("fc.weight")
        .tensor("FloatStorage", "0", 6, 0, &[3, 2], &[1, 3]);
    p.str("fc.bias")
        .global("torch._utils", "_rebuild_parameter")
        .mark();
    p.tensor("FloatStorage", "0", 6, 4, &[2], &[1])
        .op(0x88)
        .ordered_dict()
        .op(b't')
        .op(b'R');
    p.str("half").contiguous("HalfStorage", "1", &[2]);
    p.str("steps").contiguous("IntStorage", "2", &[]);
    p.op(b'u');
    // state_dict._metadata = {'': {'version': 1}}
    p.op(b'}')
        .mark()
        .str("_metadata")
        .op(b'}')
        .mark()
        .str("")
        .op(b'}');
    p.str("version").int(1).op(b's').op(b'u').op(b'u').op(b'b');
    p.str("best").float(0.5).op(b'u');
    let pkl = p.stop();
    let half = [0x00u8, 0x3c, 0x00, 0xc0]; // 1.0, -2.0
    let bytes = zip_checkpoint(
        &pkl,
        &[
            ("0", &f32_bytes(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0])),
            ("1", &half),
            ("2", &7i32.to_le_bytes()),
        ],
    );
    let (sd, kind) = load_bytes(&bytes, "synthetic.pt").unwrap();
    assert_eq!(kind, FileKind::TorchZip);
    assert_eq!(
        sd.names().collect::<Vec<_>>(),
        ["fc.weight", "fc.bias", "half", "steps"]
    );
    let w = sd.get("fc.weight").unwrap();
    assert_eq!(w.shape, [3, 2]);
    assert_eq!(w.data, TensorData::F32(vec![0.0, 3.0, 1.0, 4.0, 2.0, 5.0]));
    assert_eq!(
        sd.get("fc.bias").unwrap().data,
        TensorData::F32(vec![4.0, 5.0])
    );
    let h = sd.get("half").unwrap();
    assert_eq!(
        (h.dtype, &h.data),
        (Dtype::F16, &TensorData::F32(vec![1.0, -2.0]))
    );
    let s = sd.get("steps").unwrap();
    assert_eq!(
        (s.dtype, s.shape.len(), &s.data),
        (Dtype::I32, 0, &TensorData::I64(vec![7]))
    );
}

#[test]
fn bare_state_dict_in_a_legacy_file_with_a_storage_view() {
    // a legacy 6-field persistent id with view metadata ('k', 2, 3): elements 2..5 of 'k'
    let mut p = Pickler::new();
    p.ordered_dict().mark().str("v");
    p.global("torch._utils", "_rebuild_tensor_v2").mark();
    p.mark()
        .str("storage")
        .global("torch", "DoubleStorage")
        .str("140")
        .str("cpu")
        .int(6);
    p.mark().str("141").int(2).int(3).op(b't').op(b't').op(b'Q');
    p.int(1)
        .tuple_of(&[2])
        .tuple_of(&[1])
        .op(0x89)
        .ordered_dict()
        .op(b't')
        .op(b'R');
    p.op(b'u');
    let obj = p.stop();
    let doubles: Vec<u8> = (0..6).flat_map(|i| (i as f64).to_le_bytes()).collect();
    let bytes = legacy_checkpoint(&obj, &[("140", 6, &doubles)]);
    let (sd, kind) = load_bytes(&bytes, "old.pth").unwrap();
    assert_eq!(kind, FileKind::TorchLegacy);
    let v = sd.get("v").unwrap();
    assert_eq!(
        (v.dtype, &v.data),
        (Dtype::F64, &TensorData::F32(vec![3.0, 4.0]))
    );
}

#[test]
fn state_dict_key_is_preferred_over_model() {
    let mut p = Pickler::new();
    p.op(b'}').mark().str("model").op(b'}').str("state_dict");
    p.ordered_dict()
        .mark()
        .str("a")
        .contiguous("LongStorage", "0", &[1])
        .op(b'u');
    p.op(b'u');
    let bytes = zip_checkpoint(&p.stop(), &[("0", &5i64.to_le_bytes())]);
    let (sd, _) = load_bytes(&bytes, "c.pt").unwrap();
    assert_eq!(sd.get("a").unwrap().data, TensorData::I64(vec![5]));
}

#[test]
fn numpy_scalars_next_to_the_state_dict_are_ignored() {
    // {'state_dict': OrderedDict(w=...), 'best_epe': numpy.float64(1.5)} as pickle writes it
    let mut p = Pickler::new();
    p.op(b'}').mark().str("state_dict").ordered_dict().mark();
    p.str("w").contiguous("FloatStorage", "0", &[1]).op(b'u');
    p.str("best_epe").global("numpy.core.multiarray", "scalar");
    p.global("numpy", "dtype")
        .str("f8")
        .op(0x89)
        .op(0x88)
        .op(0x87)
        .op(b'R');
    p.mark()
        .int(3)
        .str("<")
        .op(b'N')
        .op(b'N')
        .op(b'N')
        .int(-1)
        .int(-1)
        .int(0)
        .op(b't')
        .op(b'b');
    p.global("_codecs", "encode")
        .str("\u{0}\u{0}\u{0}\u{0}\u{0}\u{0}\u{f8}?")
        .str("latin1");
    p.op(0x86).op(b'R').op(0x86).op(b'R');
    p.op(b'u');
    let bytes = zip_checkpoint(&p.stop(), &[("0", &f32_bytes(&[2.0]))]);
    let (sd, _) = load_bytes(&bytes, "np.pt").unwrap();
    assert_eq!(sd.get("w").unwrap().data, TensorData::F32(vec![2.0]));
}
