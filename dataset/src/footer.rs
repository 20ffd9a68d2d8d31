//! A check of a parquet file's footer before the parquet crate reads it: the schema's
//! child counts. parquet 58.4 reserves room for a schema element's `num_children`
//! before reading them (`Vec::with_capacity`), so a corrupt footer that claims
//! 2^31 − 1 children asks for 16 GiB at once (found by `dataset/tests/fuzz.rs`). This
//! walks the footer's thrift (compact protocol) as far as the schema and refuses a
//! count that the schema cannot hold; anything it cannot walk is left to the parquet
//! crate to report.

use std::io::{Read, Seek, SeekFrom};

/// Thrift compact-protocol types.
const LIST: u8 = 9;
const STRUCT: u8 = 12;
/// Deepest nesting walked (FileMetaData's own is 4).
const MAX_DEPTH: usize = 32;

struct Walk<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Walk<'_> {
    fn byte(&mut self) -> Option<u8> {
        let v = *self.b.get(self.pos)?;
        self.pos += 1;
        Some(v)
    }

    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..70).step_by(7) {
            let b = self.byte()?;
            v |= u64::from(b & 0x7f).checked_shl(shift)?;
            if b & 0x80 == 0 {
                return Some(v);
            }
        }
        None
    }

    fn zigzag(&mut self) -> Option<i64> {
        let v = self.varint()?;
        Some((v >> 1) as i64 ^ -((v & 1) as i64))
    }

    fn skip_bytes(&mut self, n: u64) -> Option<()> {
        let end = self.pos.checked_add(usize::try_from(n).ok()?)?;
        (end <= self.b.len()).then(|| self.pos = end)
    }

    /// A field header: `(field id, type)`, `None` at the struct's stop byte.
    fn field(&mut self, last: i16) -> Option<Option<(i16, u8)>> {
        let h = self.byte()?;
        if h == 0 {
            return Some(None);
        }
        let delta = (h >> 4) as i16;
        let id = if delta == 0 {
            i16::try_from(self.zigzag()?).ok()?
        } else {
            last.checked_add(delta)?
        };
        Some(Some((id, h & 0x0f)))
    }

    /// A list or set header: `(size, element type)`.
    fn list(&mut self) -> Option<(u64, u8)> {
        let h = self.byte()?;
        let size = match h >> 4 {
            15 => self.varint()?,
            n => u64::from(n),
        };
        Some((size, h & 0x0f))
    }

    fn skip(&mut self, ty: u8, depth: usize) -> Option<()> {
        if depth > MAX_DEPTH {
            return None;
        }
        match ty {
            1 | 2 => Some(()),
            3 => self.skip_bytes(1),
            4..=6 => self.varint().map(drop),
            7 => self.skip_bytes(8),
            8 => {
                let n = self.varint()?;
                self.skip_bytes(n)
            }
            9 | 10 => {
                let (n, elem) = self.list()?;
                for _ in 0..n {
                    // booleans in a list take a byte each
                    if elem == 1 || elem == 2 {
                        self.skip_bytes(1)?;
                    } else {
                        self.skip(elem, depth + 1)?;
                    }
                }
                Some(())
            }
            11 => {
                let n = self.varint()?;
                if n > 0 {
                    let kv = self.byte()?;
                    for _ in 0..n {
                        self.skip(kv >> 4, depth + 1)?;
                        self.skip(kv & 0x0f, depth + 1)?;
                    }
                }
                Some(())
            }
            STRUCT => {
                let mut last = 0;
                while let Some((id, t)) = self.field(last)? {
                    self.skip(t, depth + 1)?;
                    last = id;
                }
                Some(())
            }
            _ => None,
        }
    }
}

/// The schema's element count and each element's `num_children` (when set), walked
/// from a FileMetaData struct; `None` where the bytes are no such struct.
fn child_counts(footer: &[u8]) -> Option<(u64, Vec<i64>)> {
    let mut w = Walk { b: footer, pos: 0 };
    let mut last = 0;
    while let Some((id, ty)) = w.field(last)? {
        last = id;
        if id != 2 || ty != LIST {
            w.skip(ty, 1)?;
            continue;
        }
        let (n, elem) = w.list()?;
        if elem != STRUCT {
            return None;
        }
        let mut counts = vec![];
        for _ in 0..n {
            let mut last = 0;
            while let Some((id, ty)) = w.field(last)? {
                last = id;
                if id == 5 && ty == 5 {
                    counts.push(w.zigzag()?);
                } else {
                    w.skip(ty, 2)?;
                }
            }
        }
        return Some((n, counts));
    }
    None
}

/// Refuses a parquet file whose footer's schema claims more children for an element
/// than the schema holds; `Ok` for anything else (the parquet crate reads it).
pub(crate) fn check(file: &mut std::fs::File) -> Result<(), String> {
    let len = file.metadata().map_err(|e| e.to_string())?.len();
    if len < 12 {
        return Ok(());
    }
    let mut tail = [0u8; 8];
    file.seek(SeekFrom::End(-8)).map_err(|e| e.to_string())?;
    file.read_exact(&mut tail).map_err(|e| e.to_string())?;
    let footer_len = u64::from(u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]));
    if &tail[4..] != b"PAR1" || footer_len + 8 > len {
        return Ok(());
    }
    let mut footer = vec![0u8; footer_len as usize];
    file.seek(SeekFrom::End(-8 - footer_len as i64))
        .map_err(|e| e.to_string())?;
    file.read_exact(&mut footer).map_err(|e| e.to_string())?;
    file.seek(SeekFrom::Start(0)).map_err(|e| e.to_string())?;
    if let Some((n, counts)) = child_counts(&footer)
        && let Some((i, c)) = counts
            .iter()
            .enumerate()
            .find(|(_, c)| !(0..=n as i64).contains(*c))
    {
        return Err(format!(
            "corrupt parquet footer: schema element {i} claims {c} children, the schema has {n} elements"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schema_is_walked_to_its_child_counts() {
        // FileMetaData { 1: version = 1, 2: schema = [ {4: name "r", 5: num_children 1},
        // {1: type 1, 4: name "a"} ] }
        let footer = [
            0x15, 0x02, // field 1, i32, zigzag(1)
            0x19, 0x2c, // field 2, list of 2 structs
            0x48, 0x01, b'r', 0x15, 0x02, 0x00, // name "r", num_children 1, stop
            0x15, 0x02, 0x38, 0x01, b'a', 0x00, // type 1, name "a", stop
            0x00,
        ];
        assert_eq!(child_counts(&footer), Some((2, vec![1])));
        let mut huge = footer.to_vec();
        // num_children = i32::MAX
        huge.splice(8..9, [0xfe, 0xff, 0xff, 0xff, 0x0f]);
        assert_eq!(child_counts(&huge), Some((2, vec![i64::from(i32::MAX)])));
        assert_eq!(child_counts(&[0x19]), None);
    }
}
