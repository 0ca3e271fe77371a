//! A restricted pickle reader: it interprets the opcodes (protocols 2–5) that `torch.save`
//! writes for state_dicts and checkpoints, and **never executes anything**. Every GLOBAL is
//! looked up in the allow-list of [`super::globals`]; REDUCE/NEWOBJ/BINPERSID only build inert
//! values from those allowed names.
//!
//! Objects live in an arena and the stack and memo hold indices into it. That keeps Python's
//! sharing semantics (SETITEMS mutates the dict a memo entry also points at), makes cycles
//! harmless, and bounds memory: each opcode adds at most one object, so the arena is never
//! larger than the number of opcodes, which is at most the number of bytes.

use super::globals::{self, Global};
use crate::dtype::Dtype;
use crate::FormatError;
use std::collections::HashMap;

/// Index of an object in [`Pickle::objects`].
pub type Id = usize;

/// Where a tensor's elements live: a storage of the checkpoint, by key.
#[derive(Debug, Clone, PartialEq)]
pub struct StorageRef {
    /// The key: the zip entry `data/<key>`, or the legacy file's address string.
    pub key: String,
    pub dtype: Dtype,
    /// Legacy files may point into part of a storage: (offset, length) in elements.
    pub view: Option<(usize, usize)>,
}

/// What `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, ...)` describes,
/// as it sits in the arena: the storage and the two tuples by id, so that a pickle which
/// reuses one tensor many times (through the memo) costs nothing per use here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensorObj {
    /// An [`Obj::Storage`].
    pub storage: Id,
    /// In elements, from the start of the storage (or of its view).
    pub offset: usize,
    /// Tuples of non-negative ints of the same length, at most [`MAX_RANK`] (checked).
    pub size: Id,
    pub stride: Id,
}

/// Tensors of more dimensions are refused (PyTorch itself stops well before).
pub const MAX_RANK: usize = 64;

/// A tensor with its storage and shape resolved, ready to be materialized.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorRef {
    pub storage: StorageRef,
    /// In elements, from the start of the storage (or of its view).
    pub offset: usize,
    pub size: Vec<usize>,
    pub stride: Vec<usize>,
}

/// An inert unpickled value.
#[derive(Debug, Clone, PartialEq)]
pub enum Obj {
    None,
    Bool(bool),
    /// Any integer of up to 16 bytes (the legacy magic number needs 10).
    Int(i128),
    /// A longer integer, as little-endian two's complement bytes; never interpreted.
    BigInt(Vec<u8>),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Id>),
    List(Vec<Id>),
    /// Key/value pairs in insertion order (a repeated key replaces the value, as in Python).
    Dict(Vec<(Id, Id)>),
    Set(Vec<Id>),
    /// An allowed global (a class or function), not yet called.
    Global(Global),
    /// The result of BINPERSID: a storage reference.
    Storage(StorageRef),
    Tensor(TensorObj),
    /// An allowed object we do not look inside (e.g. a `torch.device`).
    Opaque(&'static str),
}

impl Obj {
    /// A short name of the kind, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Obj::None => "None",
            Obj::Bool(_) => "bool",
            Obj::Int(_) | Obj::BigInt(_) => "int",
            Obj::Float(_) => "float",
            Obj::Str(_) => "str",
            Obj::Bytes(_) => "bytes",
            Obj::Tuple(_) => "tuple",
            Obj::List(_) => "list",
            Obj::Dict(_) => "dict",
            Obj::Set(_) => "set",
            Obj::Global(_) => "class or function",
            Obj::Storage(_) => "storage",
            Obj::Tensor(_) => "tensor",
            Obj::Opaque(n) => n,
        }
    }
}

/// One decoded pickle: the arena and the object STOP returned.
#[derive(Debug, Clone)]
pub struct Pickle {
    pub objects: Vec<Obj>,
    pub root: Id,
}

impl Pickle {
    /// The object with this id (ids come from this pickle, so they are in range; `None`
    /// is returned rather than panicking if one is not).
    pub fn get(&self, id: Id) -> &Obj {
        self.objects.get(id).unwrap_or(&Obj::None)
    }

    pub fn root(&self) -> &Obj {
        self.get(self.root)
    }

    /// The string an object holds, if it is one.
    pub fn str_of(&self, id: Id) -> Option<&str> {
        match self.get(id) {
            Obj::Str(s) => Some(s),
            _ => None,
        }
    }

    /// The value of string key `key` in dict `id` (the last one, as in Python).
    pub fn dict_get(&self, id: Id, key: &str) -> Option<Id> {
        match self.get(id) {
            Obj::Dict(items) => items
                .iter()
                .rev()
                .find(|(k, _)| self.str_of(*k) == Some(key))
                .map(|&(_, v)| v),
            _ => None,
        }
    }
}

/// Decode one pickle from the start of `bytes`; returns it and the number of bytes it used
/// (the offset just after STOP). `base` is added to offsets in errors, for streams of pickles.
pub fn unpickle(bytes: &[u8], base: usize, context: &str) -> Result<(Pickle, usize), FormatError> {
    let mut m = Machine {
        bytes,
        pos: 0,
        base,
        context,
        objects: Vec::new(),
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        op_at: 0,
    };
    let root = m.run()?;
    Ok((
        Pickle {
            objects: m.objects,
            root,
        },
        m.pos,
    ))
}

struct Machine<'a> {
    bytes: &'a [u8],
    pos: usize,
    base: usize,
    context: &'a str,
    objects: Vec<Obj>,
    stack: Vec<Id>,
    marks: Vec<usize>,
    memo: HashMap<u32, Id>,
    /// Offset of the opcode being run, for errors.
    op_at: usize,
}

/// The opcode names we know, for error messages about the ones we refuse.
fn opcode_name(op: u8) -> Option<&'static str> {
    Some(match op {
        b'I' => "INT",
        b'L' => "LONG",
        b'F' => "FLOAT",
        b'S' => "STRING",
        b'V' => "UNICODE",
        b'g' => "GET",
        b'p' => "PUT",
        b'P' => "PERSID",
        b'i' => "INST",
        b'o' => "OBJ",
        0x82 => "EXT1",
        0x83 => "EXT2",
        0x84 => "EXT4",
        0x97 => "NEXT_BUFFER",
        0x98 => "READONLY_BUFFER",
        _ => return None,
    })
}

impl<'a> Machine<'a> {
    fn err(&self, what: impl std::fmt::Display) -> FormatError {
        FormatError::invalid(
            self.context,
            format!("pickle at offset {}: {what}", self.base + self.op_at),
        )
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], FormatError> {
        let bytes = self.bytes;
        let end = self.pos.checked_add(n).filter(|&e| e <= bytes.len());
        match end {
            Some(end) => {
                let s = &bytes[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            None => Err(self.err(format!(
                "truncated: needs {n} more bytes, {} are left",
                bytes.len() - self.pos
            ))),
        }
    }

    fn u8(&mut self) -> Result<u8, FormatError> {
        Ok(self.take(1)?[0])
    }

    fn fixed<const N: usize>(&mut self) -> Result<[u8; N], FormatError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    /// A length read from the stream, checked against the bytes left before anything is
    /// allocated for it.
    fn len_checked(&mut self, n: u64) -> Result<usize, FormatError> {
        let left = (self.bytes.len() - self.pos) as u64;
        if n > left {
            return Err(self.err(format!(
                "truncated: a length of {n} bytes, but {left} are left"
            )));
        }
        Ok(n as usize)
    }

    fn line(&mut self) -> Result<&'a str, FormatError> {
        let rest = &self.bytes[self.pos..];
        let nl = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| self.err("truncated: GLOBAL name without its newline"))?;
        let line = self.take(nl + 1)?;
        std::str::from_utf8(&line[..nl]).map_err(|_| self.err("GLOBAL name is not UTF-8"))
    }

    fn push(&mut self, obj: Obj) {
        self.objects.push(obj);
        self.stack.push(self.objects.len() - 1);
    }

    fn pop(&mut self) -> Result<Id, FormatError> {
        // Items below the innermost MARK belong to an outer frame.
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.err("stack underflow"));
        }
        self.stack.pop().ok_or_else(|| self.err("stack underflow"))
    }

    fn top(&self) -> Result<Id, FormatError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.err("stack underflow"));
        }
        self.stack
            .last()
            .copied()
            .ok_or_else(|| self.err("stack underflow"))
    }

    /// Everything pushed since the innermost MARK, which is removed.
    fn pop_mark(&mut self) -> Result<Vec<Id>, FormatError> {
        let mark = self
            .marks
            .pop()
            .ok_or_else(|| self.err("an opcode needs a MARK and there is none"))?;
        Ok(self.stack.split_off(mark.min(self.stack.len())))
    }

    fn obj(&self, id: Id) -> &Obj {
        self.objects.get(id).unwrap_or(&Obj::None)
    }

    fn get_memo(&mut self, key: u32) -> Result<(), FormatError> {
        let id = *self
            .memo
            .get(&key)
            .ok_or_else(|| self.err(format!("memo entry {key} was never stored")))?;
        self.stack.push(id);
        Ok(())
    }

    fn put_memo(&mut self, key: u32) -> Result<(), FormatError> {
        let id = self.top()?;
        self.memo.insert(key, id);
        Ok(())
    }

    fn string(&mut self, raw: &'a [u8], what: &str) -> Result<String, FormatError> {
        std::str::from_utf8(raw)
            .map(str::to_owned)
            .map_err(|_| self.err(format!("{what} is not valid UTF-8")))
    }

    fn set_items(&mut self, target: Id, items: Vec<Id>) -> Result<(), FormatError> {
        if !items.len().is_multiple_of(2) {
            return Err(self.err("SETITEMS with an odd number of items"));
        }
        let pairs: Vec<(Id, Id)> = items.chunks_exact(2).map(|c| (c[0], c[1])).collect();
        match self.objects.get_mut(target) {
            Some(Obj::Dict(d)) => {
                d.extend(pairs);
                Ok(())
            }
            _ => Err(self.err(format!(
                "SETITEM(S) on a {}, not a dict",
                self.obj(target).kind()
            ))),
        }
    }

    fn append(&mut self, target: Id, items: Vec<Id>, set: bool) -> Result<(), FormatError> {
        match (self.objects.get_mut(target), set) {
            (Some(Obj::List(l)), false) | (Some(Obj::Set(l)), true) => {
                l.extend(items);
                Ok(())
            }
            _ => Err(self.err(format!(
                "{} on a {}",
                if set { "ADDITEMS" } else { "APPEND(S)" },
                self.obj(target).kind()
            ))),
        }
    }

    fn not_allowed(&self, module: &str, name: &str) -> FormatError {
        self.err(format!(
            "global '{module}.{name}' is not allowed (a state_dict only needs tensors, storages and OrderedDict; nothing is executed)"
        ))
    }

    /// REDUCE and NEWOBJ: "call" an allowed global on a tuple of arguments, which only builds
    /// the inert value that call stands for.
    fn call(&mut self, func: Id, args: Id) -> Result<(), FormatError> {
        let Obj::Global(g) = *self.obj(func) else {
            return Err(self.err(format!(
                "REDUCE/NEWOBJ calls a {}, not an allowed global",
                self.obj(func).kind()
            )));
        };
        let Obj::Tuple(args) = self.obj(args) else {
            return Err(self.err(format!(
                "REDUCE/NEWOBJ arguments are a {}, not a tuple",
                self.obj(args).kind()
            )));
        };
        match globals::call(g, args, &self.objects) {
            Ok(globals::Built::New(obj)) => self.push(obj),
            Ok(globals::Built::Same(id)) => self.stack.push(id),
            Err(what) => return Err(self.err(what)),
        }
        Ok(())
    }

    fn run(&mut self) -> Result<Id, FormatError> {
        loop {
            self.op_at = self.pos;
            if self.pos >= self.bytes.len() {
                return Err(self.err("truncated: the pickle ends before its STOP opcode"));
            }
            let op = self.u8()?;
            match op {
                0x80 => {
                    let v = self.u8()?;
                    if v > 5 {
                        return Err(self.err(format!("unsupported pickle protocol {v}")));
                    }
                }
                0x95 => {
                    // FRAME: a length hint for buffered readers; only checked.
                    let n = u64::from_le_bytes(self.fixed()?);
                    self.len_checked(n)?;
                }
                b'.' => return self.pop(),
                b'(' => self.marks.push(self.stack.len()),
                b'0' => {
                    self.pop()?;
                }
                b'1' => {
                    self.pop_mark()?;
                }
                b'2' => {
                    let id = self.top()?;
                    self.stack.push(id);
                }
                // --- memo
                b'q' => {
                    let k = self.u8()? as u32;
                    self.put_memo(k)?;
                }
                b'r' => {
                    let k = u32::from_le_bytes(self.fixed()?);
                    self.put_memo(k)?;
                }
                0x94 => {
                    let k = u32::try_from(self.memo.len()).map_err(|_| self.err("memo is full"))?;
                    self.put_memo(k)?;
                }
                b'h' => {
                    let k = self.u8()? as u32;
                    self.get_memo(k)?;
                }
                b'j' => {
                    let k = u32::from_le_bytes(self.fixed()?);
                    self.get_memo(k)?;
                }
                // --- scalars
                b'N' => self.push(Obj::None),
                0x88 => self.push(Obj::Bool(true)),
                0x89 => self.push(Obj::Bool(false)),
                b'J' => {
                    let v = i32::from_le_bytes(self.fixed()?);
                    self.push(Obj::Int(v as i128));
                }
                b'K' => {
                    let v = self.u8()?;
                    self.push(Obj::Int(v as i128));
                }
                b'M' => {
                    let v = u16::from_le_bytes(self.fixed()?);
                    self.push(Obj::Int(v as i128));
                }
                0x8a => {
                    let n = self.u8()? as usize;
                    let raw = self.take(n)?;
                    self.push(long_from_le(raw));
                }
                0x8b => {
                    let n = i32::from_le_bytes(self.fixed()?);
                    if n < 0 {
                        return Err(self.err("LONG4 with a negative length"));
                    }
                    let n = self.len_checked(n as u64)?;
                    let raw = self.take(n)?;
                    self.push(long_from_le(raw));
                }
                b'G' => {
                    let v = f64::from_be_bytes(self.fixed()?);
                    self.push(Obj::Float(v));
                }
                // --- strings and bytes
                0x8c => {
                    let n = self.u8()? as usize;
                    let raw = self.take(n)?;
                    let s = self.string(raw, "SHORT_BINUNICODE")?;
                    self.push(Obj::Str(s));
                }
                b'X' => {
                    let n = u32::from_le_bytes(self.fixed()?) as u64;
                    let n = self.len_checked(n)?;
                    let raw = self.take(n)?;
                    let s = self.string(raw, "BINUNICODE")?;
                    self.push(Obj::Str(s));
                }
                0x8d => {
                    let n = u64::from_le_bytes(self.fixed()?);
                    let n = self.len_checked(n)?;
                    let raw = self.take(n)?;
                    let s = self.string(raw, "BINUNICODE8")?;
                    self.push(Obj::Str(s));
                }
                // Python 2 strings: torch loads them as str (utf-8); keep bytes if they are not.
                b'U' | b'T' => {
                    let n = if op == b'U' {
                        self.u8()? as u64
                    } else {
                        let n = i32::from_le_bytes(self.fixed()?);
                        if n < 0 {
                            return Err(self.err("BINSTRING with a negative length"));
                        }
                        n as u64
                    };
                    let n = self.len_checked(n)?;
                    let raw = self.take(n)?;
                    match std::str::from_utf8(raw) {
                        Ok(s) => self.push(Obj::Str(s.to_owned())),
                        Err(_) => self.push(Obj::Bytes(raw.to_vec())),
                    }
                }
                b'C' | b'B' | 0x8e | 0x96 => {
                    let n = match op {
                        b'C' => self.u8()? as u64,
                        b'B' => u32::from_le_bytes(self.fixed()?) as u64,
                        _ => u64::from_le_bytes(self.fixed()?),
                    };
                    let n = self.len_checked(n)?;
                    let raw = self.take(n)?;
                    self.push(Obj::Bytes(raw.to_vec()));
                }
                // --- containers
                b'}' => self.push(Obj::Dict(Vec::new())),
                b']' => self.push(Obj::List(Vec::new())),
                b')' => self.push(Obj::Tuple(Vec::new())),
                0x8f => self.push(Obj::Set(Vec::new())),
                b'd' => {
                    let items = self.pop_mark()?;
                    if items.len() % 2 != 0 {
                        return Err(self.err("DICT with an odd number of items"));
                    }
                    let pairs = items.chunks_exact(2).map(|c| (c[0], c[1])).collect();
                    self.push(Obj::Dict(pairs));
                }
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::List(items));
                }
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items));
                }
                0x91 => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Set(items));
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop()?);
                    }
                    items.reverse();
                    self.push(Obj::Tuple(items));
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let d = self.top()?;
                    self.set_items(d, vec![k, v])?;
                }
                b'u' => {
                    let items = self.pop_mark()?;
                    let d = self.top()?;
                    self.set_items(d, items)?;
                }
                b'a' => {
                    let v = self.pop()?;
                    let l = self.top()?;
                    self.append(l, vec![v], false)?;
                }
                b'e' => {
                    let items = self.pop_mark()?;
                    let l = self.top()?;
                    self.append(l, items, false)?;
                }
                0x90 => {
                    let items = self.pop_mark()?;
                    let s = self.top()?;
                    self.append(s, items, true)?;
                }
                // --- objects, all through the allow-list
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    let g = globals::resolve(module, name)
                        .ok_or_else(|| self.not_allowed(module, name))?;
                    self.push(Obj::Global(g));
                }
                0x93 => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (Obj::Str(m), Obj::Str(n)) = (self.obj(module), self.obj(name)) else {
                        return Err(self.err("STACK_GLOBAL needs two strings"));
                    };
                    let g = globals::resolve(m, n).ok_or_else(|| self.not_allowed(m, n))?;
                    self.push(Obj::Global(g));
                }
                b'R' | 0x81 => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    self.call(func, args)?;
                }
                0x92 => {
                    // NEWOBJ_EX(cls, args, kwargs): none of our globals takes keywords.
                    let kwargs = self.pop()?;
                    let args = self.pop()?;
                    let func = self.pop()?;
                    match self.obj(kwargs) {
                        Obj::Dict(d) if d.is_empty() => self.call(func, args)?,
                        _ => return Err(self.err("NEWOBJ_EX with keyword arguments")),
                    }
                }
                b'b' => {
                    // BUILD sets state on an object (e.g. the `_metadata` of a state_dict's
                    // OrderedDict). We keep no such state: pop it and leave the object.
                    self.pop()?;
                    self.top()?;
                }
                b'Q' => {
                    let pid = self.pop()?;
                    let storage =
                        globals::persistent_load(pid, &self.objects).map_err(|w| self.err(w))?;
                    self.push(Obj::Storage(storage));
                }
                other => {
                    return Err(self.err(match opcode_name(other) {
                        Some(name) => format!("unsupported pickle opcode 0x{other:02x} ({name})"),
                        None => format!("unknown pickle opcode 0x{other:02x}"),
                    }))
                }
            }
        }
    }
}

/// LONG1/LONG4 payload: little-endian two's complement, empty meaning 0.
fn long_from_le(raw: &[u8]) -> Obj {
    if raw.len() > 16 {
        return Obj::BigInt(raw.to_vec());
    }
    let negative = raw.last().is_some_and(|&b| b & 0x80 != 0);
    let mut buf = if negative { [0xffu8; 16] } else { [0u8; 16] };
    buf[..raw.len()].copy_from_slice(raw);
    Obj::Int(i128::from_le_bytes(buf))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(bytes: &[u8]) -> Result<Pickle, String> {
        unpickle(bytes, 0, "t.pkl")
            .map(|p| p.0)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn decodes_scalars_and_containers() {
        // {'a': [1, -2, 3.5, True, None], 'b': (b'xy', 'é')}, protocol 2 style
        let mut b = vec![
            0x80, 2, b'}', b'q', 0, b'(', 0x8c, 1, b'a', b']', b'(', b'K', 1,
        ];
        b.extend([b'J']);
        b.extend((-2i32).to_le_bytes());
        b.push(b'G');
        b.extend(3.5f64.to_be_bytes());
        b.extend([0x88, b'N', b'e', 0x8c, 1, b'b', b'C', 2, b'x', b'y', b'X']);
        b.extend(2u32.to_le_bytes());
        b.extend("é".as_bytes());
        b.extend([0x86, b'u', b'.']);
        let p = run(&b).unwrap();
        let a = p.dict_get(p.root, "a").unwrap();
        let Obj::List(items) = p.get(a) else { panic!() };
        let vals: Vec<&Obj> = items.iter().map(|&i| p.get(i)).collect();
        assert_eq!(
            vals,
            [
                &Obj::Int(1),
                &Obj::Int(-2),
                &Obj::Float(3.5),
                &Obj::Bool(true),
                &Obj::None
            ]
        );
        let t = p.dict_get(p.root, "b").unwrap();
        let Obj::Tuple(items) = p.get(t) else {
            panic!()
        };
        assert_eq!(p.get(items[0]), &Obj::Bytes(b"xy".to_vec()));
        assert_eq!(p.get(items[1]), &Obj::Str("é".into()));
    }

    #[test]
    fn memo_shares_mutations() {
        // d = {}; memo[0] = d; d['k'] = 1; return [d-from-memo]
        let b = [
            0x80, 2, b']', b'}', b'q', 0, 0x8c, 1, b'k', b'K', 1, b's', b'0', b'h', 0, b'a', b'.',
        ];
        // after 's' the dict is on top; '0' pops it, 'h 0' pushes it again from the memo
        let p = run(&b).unwrap();
        let Obj::List(items) = p.root() else { panic!() };
        assert_eq!(
            p.dict_get(items[0], "k").map(|i| p.get(i)),
            Some(&Obj::Int(1))
        );
    }

    #[test]
    fn long1_decodes_the_legacy_magic() {
        let mut b = vec![0x80, 2, 0x8a, 10];
        b.extend(&0x1950a86a20f9469cfc6c_i128.to_le_bytes()[..10]);
        b.push(b'.');
        assert_eq!(run(&b).unwrap().root(), &Obj::Int(0x1950a86a20f9469cfc6c));
        assert_eq!(run(&[0x8a, 1, 0xff, b'.']).unwrap().root(), &Obj::Int(-1));
        assert_eq!(run(&[0x8a, 0, b'.']).unwrap().root(), &Obj::Int(0));
    }

    #[test]
    fn refuses_what_it_does_not_know() {
        let e = run(&[0x80, 2, 0xff]).unwrap_err();
        assert!(
            e.contains("unknown pickle opcode 0xff") && e.contains("offset 2"),
            "{e}"
        );
        let e = run(b"\x80\x02cos\nsystem\n.").unwrap_err();
        assert!(e.contains("global 'os.system' is not allowed"), "{e}");
        let e = run(&[0x80, 2, b'X', 0xff, 0xff, 0xff, 0x7f, b'a']).unwrap_err();
        assert!(e.contains("truncated") && e.contains("2147483647"), "{e}");
        let e = run(&[0x80, 2, b'K', 1]).unwrap_err();
        assert!(e.contains("before its STOP"), "{e}");
        let e = run(&[b'h', 3, b'.']).unwrap_err();
        assert!(e.contains("memo entry 3"), "{e}");
        let e = run(b"(s.").unwrap_err();
        assert!(e.contains("underflow"), "{e}");
        let e = run(b"i").unwrap_err();
        assert!(e.contains("0x69 (INST)"), "{e}");
    }
}
