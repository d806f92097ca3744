//! MCAP record layouts, checked before the mcap crate parses a record.
//!
//! mcap 0.26 reads each string's u32 length from the file and allocates that many bytes before
//! it looks at how many are left, so one damaged length asks for up to 4 GiB and aborts the
//! process (found by fuzz/, in a chunk index's compression name). Walking a record's fields
//! first, with every length checked against the bytes that follow it, makes that an error
//! naming the record. Maps and vectors of numbers need no check: the crate reads them one
//! entry at a time and stops at the record's end.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

/// One field of a record's layout, as far as lengths matter.
#[derive(Clone, Copy)]
enum Field {
    /// Fixed-size numbers, this many bytes in all.
    Fixed(usize),
    /// A u32 length and that many bytes of UTF-8.
    Str,
    /// A u32 byte length, then string pairs.
    StrMap,
    /// A u32 byte length, then entries of this many bytes (a map of numbers).
    NumberMap(usize),
    /// Whatever is left (message data, a schema's or chunk's own checked length).
    Rest,
}

use Field::{Fixed, NumberMap, Rest, Str, StrMap};

/// The fields of each record type (MCAP specification, version 0), up to the last one whose
/// length matters; later fields and any appended by newer versions are not looked at.
fn layout(opcode: u8) -> &'static [Field] {
    match opcode {
        0x01 => &[Str, Str],                                // Header: profile, library
        0x03 => &[Fixed(2), Str, Str, Rest],                // Schema: id, name, encoding, data
        0x04 => &[Fixed(4), Str, Str, StrMap],              // Channel: ids, topic, encoding, metadata
        0x06 => &[Fixed(28), Str, Rest],                    // Chunk: times, size, CRC, compression
        0x08 => &[Fixed(32), NumberMap(10), Fixed(8), Str], // Chunk index: .., offsets, .., compression
        0x09 => &[Fixed(16), Str, Str, Rest],               // Attachment: times, name, media type
        0x0A => &[Fixed(40), Str, Str],                     // Attachment index: .., name, media type
        0x0C => &[Str, StrMap],                             // Metadata: name, map
        0x0D => &[Fixed(16), Str],                          // Metadata index: offset, length, name
        _ => &[],
    }
}

/// Checks that every length in record `opcode`'s `body` fits in the body, reading the fields
/// where the crate will read them.
pub(super) fn check_record(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut at = 0usize;
    let damaged = |what: &str, at: usize| {
        format!(
            "record 0x{opcode:02x}: {what} at byte {at} runs past the record's {} bytes",
            body.len()
        )
    };
    let prefixed = |at: usize| -> Option<usize> {
        let len = u32::from_le_bytes(body.get(at..at + 4)?.try_into().ok()?) as usize;
        (len <= body.len() - at - 4).then_some(at + 4 + len)
    };
    for field in layout(opcode) {
        at = match *field {
            Fixed(n) if at + n <= body.len() => at + n,
            Fixed(_) => return Err(damaged("a fixed field", at)),
            Str => prefixed(at).ok_or_else(|| damaged("a length", at))?,
            // The crate reads whole entries while fewer than the map's length are read, so the
            // map ends on the first entry boundary at or past its length.
            NumberMap(entry) => {
                let end = prefixed(at).ok_or_else(|| damaged("a map's length", at))?;
                let entries = (end - at - 4).div_ceil(entry);
                let end = at + 4 + entries * entry;
                if end > body.len() {
                    return Err(damaged("a map's last entry", at));
                }
                end
            }
            StrMap => {
                let end = prefixed(at).ok_or_else(|| damaged("a map's length", at))?;
                let mut entry = at + 4;
                while entry < end {
                    entry = prefixed(entry).ok_or_else(|| damaged("a map key", entry))?;
                    entry = prefixed(entry).ok_or_else(|| damaged("a map value", entry))?;
                }
                entry
            }
            Rest => body.len(),
        };
    }
    Ok(())
}

/// Checks the records of an MCAP file's summary section (found through its footer) before
/// the crate's summary reader parses them. A file without a summary, or whose footer does not
/// name one, passes: the reader then finds none.
pub(super) fn check_summary(file: &mut File) -> std::io::Result<Result<(), String>> {
    // The footer record (opcode, length 20, body) sits just before the closing magic.
    const FOOTER: u64 = 1 + 8 + 20;
    let size = file.metadata()?.len();
    let Some(footer_at) = size.checked_sub(8 + FOOTER) else {
        return Ok(Ok(()));
    };
    let mut footer = [0u8; FOOTER as usize];
    file.seek(SeekFrom::Start(footer_at))?;
    file.read_exact(&mut footer)?;
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().expect("8 bytes"));
    if footer[0] != 0x02 || summary_start == 0 || summary_start >= footer_at {
        return Ok(Ok(()));
    }
    file.seek(SeekFrom::Start(summary_start))?;
    let mut left = footer_at - summary_start;
    let mut section = std::io::BufReader::new(file.take(left));
    let mut body = Vec::new();
    while left >= 9 {
        let mut head = [0u8; 9];
        section.read_exact(&mut head)?;
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        if len > left - 9 {
            return Ok(Err(format!(
                "summary record 0x{:02x} claims {len} bytes, {} are left before the footer",
                head[0],
                left - 9
            )));
        }
        body.resize(len as usize, 0);
        section.read_exact(&mut body)?;
        if let Err(e) = check_record(head[0], &body) {
            return Ok(Err(format!("summary {e}")));
        }
        left -= 9 + len;
    }
    Ok(Ok(()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut b = (s.len() as u32).to_le_bytes().to_vec();
        b.extend_from_slice(s.as_bytes());
        b
    }

    #[test]
    fn a_length_past_the_record_is_an_error_and_an_intact_record_passes() {
        // Channel: id, schema id, topic, encoding, metadata {"k": "v"}.
        let mut channel = vec![1, 0, 1, 0];
        channel.extend(string("/a"));
        channel.extend(string("cdr"));
        let map: Vec<u8> = [string("k"), string("v")].concat();
        channel.extend((map.len() as u32).to_le_bytes());
        channel.extend(&map);
        assert_eq!(check_record(0x04, &channel), Ok(()));

        let mut topic_too_long = channel.clone();
        topic_too_long[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = check_record(0x04, &topic_too_long).unwrap_err();
        assert!(e.contains("0x04") && e.contains("byte 4"), "{e}");

        let mut value_too_long = channel.clone();
        let value_at = channel.len() - 5;
        value_too_long[value_at..value_at + 4].copy_from_slice(&1000u32.to_le_bytes());
        assert!(check_record(0x04, &value_too_long)
            .unwrap_err()
            .contains("map value"));

        assert!(check_record(0x04, &channel[..3]).is_err(), "cut inside the ids");
        assert_eq!(
            check_record(0x05, &[0; 3]),
            Ok(()),
            "layouts without lengths pass"
        );
    }
}
