//! Builders for hand-made checkpoints: a pickle writer that emits the opcodes `torch.save`
//! does, and the zip / legacy containers around it. Written for the tests from the format
//! descriptions; they are the "independent" way of producing bytes the loaders must accept
//! or refuse.
#![allow(dead_code)]

use std::io::{Cursor, Write};

/// Emits pickle opcodes (protocol 2, plus STACK_GLOBAL for hostile cases).
#[derive(Default)]
pub struct Pickler {
    pub out: Vec<u8>,
}

impl Pickler {
    pub fn new() -> Self {
        let mut p = Self::default();
        p.out.extend([0x80, 2]);
        p
    }
    pub fn op(&mut self, b: u8) -> &mut Self {
        self.out.push(b);
        self
    }
    pub fn mark(&mut self) -> &mut Self {
        self.op(b'(')
    }
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.out.push(b'X');
        self.out.extend((s.len() as u32).to_le_bytes());
        self.out.extend(s.as_bytes());
        self
    }
    pub fn int(&mut self, v: i32) -> &mut Self {
        self.out.push(b'J');
        self.out.extend(v.to_le_bytes());
        self
    }
    pub fn float(&mut self, v: f64) -> &mut Self {
        self.out.push(b'G');
        self.out.extend(v.to_be_bytes());
        self
    }
    pub fn global(&mut self, module: &str, name: &str) -> &mut Self {
        self.out.push(b'c');
        self.out.extend(format!("{module}\n{name}\n").as_bytes());
        self
    }
    pub fn tuple_of(&mut self, v: &[usize]) -> &mut Self {
        self.mark();
        for &x in v {
            self.int(x as i32);
        }
        self.op(b't')
    }
    pub fn ordered_dict(&mut self) -> &mut Self {
        self.global("collections", "OrderedDict").op(b')').op(b'R')
    }
    /// `_rebuild_tensor_v2(('storage', torch.<storage>, key, 'cpu', numel), offset, size, stride, False, OrderedDict())`
    pub fn tensor(
        &mut self,
        storage: &str,
        key: &str,
        numel: usize,
        offset: usize,
        size: &[usize],
        stride: &[usize],
    ) -> &mut Self {
        self.global("torch._utils", "_rebuild_tensor_v2").mark();
        self.mark()
            .str("storage")
            .global("torch", storage)
            .str(key)
            .str("cpu");
        self.int(numel as i32).op(b't').op(b'Q');
        self.int(offset as i32).tuple_of(size).tuple_of(stride);
        self.op(0x89).ordered_dict().op(b't').op(b'R')
    }
    pub fn contiguous(&mut self, storage: &str, key: &str, size: &[usize]) -> &mut Self {
        let mut stride = vec![1usize; size.len()];
        for i in (0..size.len().saturating_sub(1)).rev() {
            stride[i] = stride[i + 1] * size[i + 1];
        }
        let numel = size.iter().product();
        self.tensor(storage, key, numel, 0, size, &stride)
    }
    pub fn stop(&mut self) -> Vec<u8> {
        self.out.push(b'.');
        std::mem::take(&mut self.out)
    }
}

/// A pickled `OrderedDict` of float tensors `name -> storage key` (contiguous).
pub fn state_dict_pickle(tensors: &[(&str, &str, &[usize])]) -> Vec<u8> {
    let mut p = Pickler::new();
    p.ordered_dict().mark();
    for (name, key, size) in tensors {
        p.str(name).contiguous("FloatStorage", key, size);
    }
    p.op(b'u').stop()
}

pub fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A zip checkpoint as torch writes it: STORED entries under `archive/`.
pub fn zip_checkpoint(pkl: &[u8], storages: &[(&str, &[u8])]) -> Vec<u8> {
    use zip::write::SimpleFileOptions;
    let mut z = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let opt = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    z.start_file("archive/data.pkl", opt).unwrap();
    z.write_all(pkl).unwrap();
    z.start_file("archive/byteorder", opt).unwrap();
    z.write_all(b"little").unwrap();
    for (key, bytes) in storages {
        z.start_file(format!("archive/data/{key}"), opt).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.start_file("archive/version", opt).unwrap();
    z.write_all(b"3\n").unwrap();
    z.finish().unwrap().into_inner()
}

/// The four pickles a legacy file opens with, `object` being the 4th; storage keys and their
/// element counts + bytes follow.
pub fn legacy_checkpoint(object: &[u8], storages: &[(&str, usize, &[u8])]) -> Vec<u8> {
    let mut out = vec![0x80, 2, 0x8a, 10];
    out.extend(&0x1950a86a20f9469cfc6c_u128.to_le_bytes()[..10]);
    out.push(b'.');
    out.extend([0x80, 2, b'M', 0xe9, 0x03, b'.']); // 1001
    let mut sys = Pickler::new();
    sys.op(b'}').mark().str("protocol_version").int(1001);
    sys.str("little_endian").op(0x88).op(b'u');
    out.extend(sys.stop());
    out.extend(object);
    let mut keys = Pickler::new();
    keys.op(b']').mark();
    for (k, _, _) in storages {
        keys.str(k);
    }
    keys.op(b'e');
    out.extend(keys.stop());
    for (_, count, bytes) in storages {
        out.extend((*count as i64).to_le_bytes());
        out.extend(*bytes);
    }
    out
}

/// `Evil.__reduce__ = lambda self: (<module>.<name>, (cmd,))`, pickled with GLOBAL (protocol 2).
pub fn hostile_global(module: &str, name: &str, cmd: &str) -> Vec<u8> {
    let mut p = Pickler::new();
    p.global(module, name).str(cmd).op(0x85).op(b'R');
    p.stop()
}

/// The same with protocol 4's STACK_GLOBAL and FRAME, as `pickle.dumps(Evil(), 4)` writes.
pub fn hostile_stack_global(module: &str, name: &str, cmd: &str) -> Vec<u8> {
    let mut body = Vec::new();
    for s in [module, name] {
        body.push(0x8c);
        body.push(s.len() as u8);
        body.extend(s.as_bytes());
        body.push(0x94);
    }
    body.extend([0x93, 0x94, 0x8c, cmd.len() as u8]);
    body.extend(cmd.as_bytes());
    body.extend([0x94, 0x85, 0x94, b'R', 0x94, b'.']);
    let mut out = vec![0x80, 4, 0x95];
    out.extend((body.len() as u64).to_le_bytes());
    out.extend(body);
    out
}
