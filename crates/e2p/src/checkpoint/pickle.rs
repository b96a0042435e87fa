//! A small pickle virtual machine for torch checkpoints (protocols 2–4). Tensors come out as records
//! (`_rebuild_tensor_v2`), storages as persistent-id references, `OrderedDict` as a dict, and every other
//! class (ConfigParser, PosixPath, ...) as an inert placeholder; nothing is ever executed or imported.
//! Errors give the byte offset inside the pickle.
//!
//! Accepted opcodes: PROTO, FRAME, STOP; MARK, the empty containers, TUPLE/TUPLE1-3, LIST, DICT,
//! SETITEM(S), APPEND(S); the string, bytes and number opcodes, NONE, NEWTRUE/NEWFALSE; GLOBAL and
//! STACK_GLOBAL (a name only, nothing is imported); REDUCE and NEWOBJ (as above); BUILD (the state is
//! dropped); BINPERSID (torch storages); the memo opcodes, POP and DUP. Everything else (INST, OBJ,
//! EXT1-4, PERSID, the set and frozenset opcodes, ...) is refused by name and offset. A call into a
//! module that can run code or reach the system (`os.system`, `builtins.eval`, `subprocess.Popen`,
//! ...) is refused too, although it would not run: a checkpoint that asks for one is not a checkpoint.

/// Modules whose callables run code, import, or reach files, processes or the network.
fn runs_code(module: &str) -> bool {
    const MODULES: [&str; 21] = [
        "os",
        "posix",
        "nt",
        "subprocess",
        "sys",
        "builtins",
        "__builtin__",
        "shutil",
        "socket",
        "importlib",
        "runpy",
        "pickle",
        "_pickle",
        "marshal",
        "pty",
        "commands",
        "webbrowser",
        "ctypes",
        "code",
        "multiprocessing",
        "signal",
    ];
    let root = module.split('.').next().unwrap_or(module);
    MODULES.contains(&root)
}

/// A decoded pickle value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Python's `None`.
    None,
    /// A bool.
    Bool(bool),
    /// An int (64-bit).
    Int(i64),
    /// A float.
    Float(f64),
    /// A str.
    Str(String),
    /// A bytes object.
    Bytes(Vec<u8>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A list.
    List(Vec<Value>),
    /// A dict, its items in insertion order.
    Dict(Vec<(Value, Value)>),
    /// A `module.name` global.
    Global(String, String),
    /// An instance of a class we do not model.
    Object(String, String),
    /// `('storage', type, key, location, numel, ...)`.
    Storage {
        /// The storage class name (`FloatStorage`, ...).
        dtype: String,
        /// The storage's key in the archive's data folder.
        key: String,
        /// Elements in the storage.
        numel: usize,
    },
    /// A tensor view onto a storage.
    Tensor {
        /// The storage viewed.
        storage: Box<Value>,
        /// Offset of the first element, in elements.
        offset: usize,
        /// The view's shape.
        size: Vec<usize>,
        /// The view's strides, in elements.
        stride: Vec<usize>,
    },
}

impl Value {
    /// Dict lookup by string key.
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Dict(items) => items
                .iter()
                .find(|(k, _)| matches!(k, Value::Str(s) if s == key))
                .map(|(_, v)| v),
            _ => None,
        }
    }
}

enum Item {
    Mark,
    V(Value),
}

fn as_usizes(v: &Value) -> Option<Vec<usize>> {
    match v {
        Value::Tuple(x) | Value::List(x) => x
            .iter()
            .map(|e| {
                if let Value::Int(i) = e {
                    usize::try_from(*i).ok()
                } else {
                    None
                }
            })
            .collect(),
        _ => None,
    }
}

/// Runs the pickle in `data` from `pos`; returns the value and the position after STOP.
pub fn load(data: &[u8], mut pos: usize) -> Result<(Value, usize), (u64, String)> {
    let mut stack: Vec<Item> = Vec::new();
    let mut memo: std::collections::HashMap<u32, Value> = std::collections::HashMap::new();
    let fail = |p: usize, what: &str| Err((p as u64, what.to_string()));
    macro_rules! take {
        ($n:expr) => {{
            let n: usize = $n;
            let s = data
                .get(pos..pos + n)
                .ok_or((pos as u64, format!("{n} more pickle bytes")))?;
            pos += n;
            s
        }};
    }
    macro_rules! pop {
        () => {
            match stack.pop() {
                Some(Item::V(v)) => v,
                _ => return fail(pos, "a value on the pickle stack"),
            }
        };
    }
    macro_rules! pop_mark {
        () => {{
            let i = stack
                .iter()
                .rposition(|x| matches!(x, Item::Mark))
                .ok_or((pos as u64, "a MARK on the pickle stack".to_string()))?;
            let items: Vec<Value> = stack
                .drain(i + 1..)
                .map(|x| if let Item::V(v) = x { v } else { Value::None })
                .collect();
            stack.pop();
            items
        }};
    }
    loop {
        let at = pos;
        let op = take!(1)[0];
        match op {
            0x80 => {
                take!(1);
            }
            0x95 => {
                take!(8);
            }
            b'.' => {
                let v = pop!();
                return Ok((v, pos));
            }
            b'(' => stack.push(Item::Mark),
            b'}' => stack.push(Item::V(Value::Dict(Vec::new()))),
            b']' => stack.push(Item::V(Value::List(Vec::new()))),
            b')' => stack.push(Item::V(Value::Tuple(Vec::new()))),
            b't' => {
                let items = pop_mark!();
                stack.push(Item::V(Value::Tuple(items)));
            }
            b'l' => {
                let items = pop_mark!();
                stack.push(Item::V(Value::List(items)));
            }
            b'd' => {
                let items = pop_mark!();
                let pairs = items.chunks_exact(2).map(|c| (c[0].clone(), c[1].clone())).collect();
                stack.push(Item::V(Value::Dict(pairs)));
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    return fail(at, "tuple items on the pickle stack");
                }
                let items: Vec<Value> = stack
                    .drain(stack.len() - n..)
                    .map(|x| if let Item::V(v) = x { v } else { Value::None })
                    .collect();
                stack.push(Item::V(Value::Tuple(items)));
            }
            b's' | b'u' => {
                let pairs: Vec<(Value, Value)> = if op == b's' {
                    let v = pop!();
                    let k = pop!();
                    vec![(k, v)]
                } else {
                    let items = pop_mark!();
                    items.chunks_exact(2).map(|c| (c[0].clone(), c[1].clone())).collect()
                };
                match stack.last_mut() {
                    Some(Item::V(Value::Dict(d))) => d.extend(pairs),
                    Some(Item::V(Value::Object(..))) => {}
                    _ => return fail(at, "a dict under SETITEM(S)"),
                }
            }
            b'a' | b'e' => {
                let items = if op == b'a' { vec![pop!()] } else { pop_mark!() };
                match stack.last_mut() {
                    Some(Item::V(Value::List(l))) => l.extend(items),
                    Some(Item::V(Value::Object(..))) => {}
                    _ => return fail(at, "a list under APPEND(S)"),
                }
            }
            b'X' | 0x8c | 0x8d | b'T' | b'U' | b'B' | b'C' | 0x8e => {
                let n = match op {
                    b'X' | b'T' | b'B' => u32::from_le_bytes(take!(4).try_into().expect("4 bytes")) as usize,
                    0x8d | 0x8e => u64::from_le_bytes(take!(8).try_into().expect("8 bytes")) as usize,
                    _ => take!(1)[0] as usize,
                };
                let s = take!(n);
                let v = if matches!(op, b'B' | b'C' | 0x8e) {
                    Value::Bytes(s.to_vec())
                } else {
                    Value::Str(String::from_utf8_lossy(s).into_owned())
                };
                stack.push(Item::V(v));
            }
            b'J' => stack.push(Item::V(Value::Int(
                i32::from_le_bytes(take!(4).try_into().expect("4 bytes")) as i64,
            ))),
            b'K' => stack.push(Item::V(Value::Int(take!(1)[0] as i64))),
            b'M' => stack.push(Item::V(Value::Int(
                u16::from_le_bytes(take!(2).try_into().expect("2 bytes")) as i64,
            ))),
            0x8a => {
                let n = take!(1)[0] as usize;
                let b = take!(n);
                if n > 8 {
                    // Big integers (the legacy format's magic number) are kept opaque.
                    stack.push(Item::V(Value::Bytes(b.to_vec())));
                    continue;
                }
                let mut v: i64 = 0;
                for (i, &x) in b.iter().enumerate() {
                    v |= (x as i64) << (8 * i);
                }
                if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                stack.push(Item::V(Value::Int(v)));
            }
            b'G' => stack.push(Item::V(Value::Float(f64::from_be_bytes(
                take!(8).try_into().expect("8 bytes"),
            )))),
            b'N' => stack.push(Item::V(Value::None)),
            0x88 => stack.push(Item::V(Value::Bool(true))),
            0x89 => stack.push(Item::V(Value::Bool(false))),
            b'c' => {
                let mut line = || -> Result<String, (u64, String)> {
                    let end = data[pos..]
                        .iter()
                        .position(|&b| b == b'\n')
                        .ok_or((pos as u64, "a newline after a GLOBAL name".to_string()))?;
                    let s = String::from_utf8_lossy(&data[pos..pos + end]).into_owned();
                    pos += end + 1;
                    Ok(s)
                };
                let (m, n) = (line()?, line()?);
                stack.push(Item::V(Value::Global(m, n)));
            }
            0x93 => {
                let n = pop!();
                let m = pop!();
                match (m, n) {
                    (Value::Str(m), Value::Str(n)) => stack.push(Item::V(Value::Global(m, n))),
                    _ => return fail(at, "STACK_GLOBAL module and name strings"),
                }
            }
            b'R' | 0x81 => {
                let args = pop!();
                let callable = pop!();
                let v = match (&callable, &args) {
                    (Value::Global(m, n), Value::Tuple(a))
                        if m == "torch._utils" && n == "_rebuild_tensor_v2" && a.len() >= 4 =>
                    {
                        let offset = if let Value::Int(o) = a[1] {
                            o.max(0) as usize
                        } else {
                            return fail(at, "a tensor storage offset");
                        };
                        let size = as_usizes(&a[2]).ok_or((at as u64, "a tensor size tuple".to_string()))?;
                        let stride = as_usizes(&a[3]).ok_or((at as u64, "a tensor stride tuple".to_string()))?;
                        Value::Tensor {
                            storage: Box::new(a[0].clone()),
                            offset,
                            size,
                            stride,
                        }
                    }
                    (Value::Global(m, n), _) if m == "collections" && n == "OrderedDict" => Value::Dict(Vec::new()),
                    (Value::Global(m, n), _) if runs_code(m) => {
                        return fail(
                            at,
                            &format!(
                                "a checkpoint's classes and tensors, not a call of {m}.{n} (a module that \
                                 runs code or reaches the system; refused, nothing was run)"
                            ),
                        )
                    }
                    (Value::Global(m, n), _) => Value::Object(m.clone(), n.clone()),
                    _ => Value::Object(String::new(), String::new()),
                };
                stack.push(Item::V(v));
            }
            b'b' => {
                let _state = pop!();
                if !matches!(stack.last(), Some(Item::V(_))) {
                    return fail(at, "an object under BUILD");
                }
            }
            b'Q' => {
                let pid = pop!();
                let v = match &pid {
                    Value::Tuple(p) if p.len() >= 5 && p[0] == Value::Str("storage".into()) => {
                        let dtype = match &p[1] {
                            Value::Global(_, n) | Value::Str(n) => n.clone(),
                            _ => return fail(at, "a storage type"),
                        };
                        let key = match &p[2] {
                            Value::Str(k) => k.clone(),
                            Value::Int(i) => i.to_string(),
                            _ => return fail(at, "a storage key"),
                        };
                        let numel = if let Value::Int(n) = p[4] {
                            n.max(0) as usize
                        } else {
                            return fail(at, "a storage element count");
                        };
                        Value::Storage { dtype, key, numel }
                    }
                    _ => return fail(at, "a ('storage', ...) persistent id"),
                };
                stack.push(Item::V(v));
            }
            b'q' | b'r' | 0x94 => {
                let idx = match op {
                    b'q' => take!(1)[0] as u32,
                    b'r' => u32::from_le_bytes(take!(4).try_into().expect("4 bytes")),
                    _ => memo.len() as u32,
                };
                match stack.last() {
                    Some(Item::V(v)) => {
                        memo.insert(idx, v.clone());
                    }
                    _ => return fail(at, "a value to memoize"),
                }
            }
            b'h' | b'j' => {
                let idx = if op == b'h' {
                    take!(1)[0] as u32
                } else {
                    u32::from_le_bytes(take!(4).try_into().expect("4 bytes"))
                };
                let v = memo
                    .get(&idx)
                    .cloned()
                    .ok_or((at as u64, format!("memo entry {idx}")))?;
                stack.push(Item::V(v));
            }
            b'0' => {
                stack.pop();
            }
            b'2' => {
                let v = pop!();
                stack.push(Item::V(v.clone()));
                stack.push(Item::V(v));
            }
            other => return fail(at, &format!("a supported pickle opcode, found {other:#04x}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The classic payload: `os.system('touch …')` by GLOBAL and REDUCE (protocol 0 text), and the
    /// same by STACK_GLOBAL (protocol 4), and `builtins.eval`: each refused with its name and offset,
    /// and nothing run.
    #[test]
    fn a_malicious_pickle_is_refused_and_runs_nothing() {
        let marker = std::env::temp_dir().join(format!("polfuse-pwned-{}", std::process::id()));
        let cmd = format!("touch {}", marker.display());
        let short = |s: &str| [&[0x8c, s.len() as u8][..], s.as_bytes()].concat();
        // GLOBAL and REDUCE on a tuple of one string.
        let global = [&b"cos\nsystem\n("[..], &short(&cmd), b"tR."].concat();
        // The same by STACK_GLOBAL, protocol 4.
        let stack = [
            &[0x80, 4][..],
            &short("os"),
            &short("system"),
            &[0x93],
            &short(&cmd),
            b"\x85R.",
        ]
        .concat();
        let eval = [&b"cbuiltins\neval\n("[..], &short("1+1"), b"tR."].concat();
        // Protocol 0's STRING opcode is not among those read at all.
        let text = format!("cos\nsystem\n(S'{cmd}'\ntR.").into_bytes();
        for (bytes, says) in [
            (global, "call of os.system"),
            (stack, "call of os.system"),
            (eval, "call of builtins.eval"),
            (text, "found 0x53"),
        ] {
            let (offset, msg) = load(&bytes, 0).unwrap_err();
            assert!(msg.contains(says), "{msg}");
            assert!(offset > 0 && (offset as usize) < bytes.len(), "offset {offset}");
        }
        assert!(!marker.exists(), "the payload ran");
    }

    #[test]
    fn ordinary_classes_stay_inert_placeholders() {
        let bytes = b"cconfigparser\nConfigParser\n)R.";
        let (v, _) = load(bytes, 0).unwrap();
        assert_eq!(v, Value::Object("configparser".into(), "ConfigParser".into()));
    }
}
