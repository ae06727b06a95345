//! Data lines of a text file (not blank, not a `#` comment) and their fields.

use std::io::BufRead;
use std::ops::Range;

use crate::input::ReadErrorKind;

/// Reads a file line by line into one reused buffer and hands out its data lines (not blank, not
/// a `#` comment), trimmed of leading whitespace and of the line end.
pub(super) struct DataLines<R> {
    pub(super) reader: R,
    pub(super) buf: Vec<u8>,
    /// 1-based number of the line last read (0 before the first).
    pub(super) line: u64,
    pub(super) finished: bool,
}

impl<R: BufRead> DataLines<R> {
    pub(super) fn new(reader: R) -> Self {
        Self { reader, buf: Vec::with_capacity(256), line: 0, finished: false }
    }

    /// The next data line, `None` at the end of the file. After an I/O error the file is done.
    pub(super) fn next_data(&mut self) -> Option<Result<&str, ReadErrorKind>> {
        Some(self.next_data_bytes()?.and_then(|(bytes, start)| utf8_line(bytes, start)))
    }

    /// [`next_data`](Self::next_data) before the UTF-8 check: the bytes of the next data line and
    /// where they start in the raw line (for [`utf8_line`]).
    pub(super) fn next_data_bytes(&mut self) -> Option<Result<(&[u8], usize), ReadErrorKind>> {
        let range = loop {
            if self.finished {
                return None;
            }
            self.buf.clear();
            match self.reader.read_until(b'\n', &mut self.buf) {
                Ok(0) => {
                    self.finished = true;
                    return None;
                }
                Ok(_) => self.line += 1,
                Err(error) => {
                    self.finished = true;
                    self.line += 1;
                    return Some(Err(ReadErrorKind::Io { error }));
                }
            }
            if let Some(range) = data_range(&self.buf, self.line == 1) {
                break range;
            }
        };
        let start = range.start;
        Some(Ok((&self.buf[range], start)))
    }
}

/// A data line as text, or the error naming its first byte that is not UTF-8 (1-based, counted
/// in the raw line, whose data starts at byte `start`).
pub(super) fn utf8_line(bytes: &[u8], start: usize) -> Result<&str, ReadErrorKind> {
    std::str::from_utf8(bytes).map_err(|e| ReadErrorKind::NonUtf8 { byte: start + e.valid_up_to() + 1 })
}

/// The byte range of the data in a raw line, or `None` for a blank or comment line.
pub(super) fn data_range(buf: &[u8], first_line: bool) -> Option<Range<usize>> {
    let mut end = buf.len();
    if end > 0 && buf[end - 1] == b'\n' {
        end -= 1;
    }
    if end > 0 && buf[end - 1] == b'\r' {
        end -= 1;
    }
    let mut start = 0;
    if first_line && buf[..end].starts_with(b"\xEF\xBB\xBF") {
        start = 3;
    }
    while start < end && buf[start].is_ascii_whitespace() {
        start += 1;
    }
    (start < end && buf[start] != b'#').then_some(start..end)
}

/// Splits `line` on runs of ASCII whitespace, storing the first `out.len()` fields in `out`, and
/// returns how many fields the line has in all.
pub(super) fn split_whitespace_into<'a>(line: &'a str, out: &mut [&'a str]) -> usize {
    let bytes = line.as_bytes();
    let mut count = 0;
    let mut i = 0;
    loop {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i == bytes.len() {
            return count;
        }
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        // `start` and `i` sit next to ASCII bytes (or the ends), so they are char boundaries.
        if let Some(slot) = out.get_mut(count) {
            *slot = &line[start..i];
        }
        count += 1;
    }
}

/// Splits `line` on commas, trimming ASCII whitespace around each field, storing the first
/// `out.len()` fields in `out`, and returns how many fields the line has in all.
pub(super) fn split_commas_into<'a>(line: &'a str, out: &mut [&'a str]) -> usize {
    let mut count = 0;
    for field in line.split(',') {
        if let Some(slot) = out.get_mut(count) {
            *slot = field.trim_ascii();
        }
        count += 1;
    }
    count
}
