//! Data lines of a text file (not blank, not a `#` comment) and their fields.

use std::io::BufRead;
use std::ops::Range;

use crate::input::ReadErrorKind;

/// Reads a file line by line and hands out its data lines (not blank, not a `#` comment),
/// trimmed of leading whitespace and of the line end. A line that lies whole in the reader's
/// buffer is handed out from there (no copy); only one that straddles two reads, or the last line
/// without a line end, is copied into `buf`.
pub(super) struct DataLines<R> {
    pub(super) reader: R,
    buf: Vec<u8>,
    /// Bytes of the reader's buffer taken by the line handed out last, consumed at the next call.
    pending: usize,
    /// 1-based number of the line last read (0 before the first).
    pub(super) line: u64,
    finished: bool,
}

impl<R: BufRead> DataLines<R> {
    pub(super) fn new(reader: R) -> Self {
        Self { reader, buf: Vec::with_capacity(256), pending: 0, line: 0, finished: false }
    }

    /// The next data line, `None` at the end of the file. After an I/O error the file is done.
    pub(super) fn next_data(&mut self) -> Option<Result<&str, ReadErrorKind>> {
        Some(self.next_data_bytes()?.and_then(|(bytes, start)| utf8_line(bytes, start)))
    }

    /// [`next_data`](Self::next_data) before the UTF-8 check: the bytes of the next data line and
    /// where they start in the raw line (for [`utf8_line`]).
    pub(super) fn next_data_bytes(&mut self) -> Option<Result<(&[u8], usize), ReadErrorKind>> {
        loop {
            if self.finished {
                return None;
            }
            self.reader.consume(std::mem::take(&mut self.pending));
            let first_line = self.line == 0;
            let whole = match self.reader.fill_buf() {
                Ok([]) => {
                    self.finished = true;
                    return None;
                }
                Ok(available) => {
                    memchr::memchr(b'\n', available).map(|end| (end + 1, data_range(&available[..=end], first_line)))
                }
                Err(error) if error.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(error) => {
                    // The line that failed counts as read.
                    self.line += 1;
                    return Some(Err(io_failure(&mut self.finished, error)));
                }
            };
            self.line += 1;
            match whole {
                Some((len, range)) => {
                    self.pending = len;
                    let Some(range) = range else { continue };
                    // The same bytes again: `fill_buf` does no I/O while its buffer is not consumed.
                    let start = range.start;
                    return Some(match self.reader.fill_buf() {
                        Ok(available) if available.len() >= len => Ok((&available[range], start)),
                        Ok(_) => Err(io_failure(
                            &mut self.finished,
                            std::io::Error::other("the read buffer changed without a read"),
                        )),
                        Err(error) => Err(io_failure(&mut self.finished, error)),
                    });
                }
                None => {
                    self.buf.clear();
                    if let Err(error) = self.reader.read_until(b'\n', &mut self.buf) {
                        return Some(Err(io_failure(&mut self.finished, error)));
                    }
                    if let Some(range) = data_range(&self.buf, first_line) {
                        let start = range.start;
                        return Some(Ok((&self.buf[range], start)));
                    }
                }
            }
        }
    }
}

/// An I/O error of the current line: the file is done.
fn io_failure(finished: &mut bool, error: std::io::Error) -> ReadErrorKind {
    *finished = true;
    ReadErrorKind::Io { error }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufReader, Cursor};

    /// Every data line as (line number, bytes, start), read through a buffer of `capacity` bytes.
    fn data_lines(text: &[u8], capacity: usize) -> Vec<(u64, Vec<u8>, usize)> {
        let mut lines = DataLines::new(BufReader::with_capacity(capacity, Cursor::new(text)));
        let mut out = Vec::new();
        while let Some(next) = lines.next_data_bytes() {
            let (bytes, start) = next.map(|(b, s)| (b.to_vec(), s)).expect("no I/O error on a cursor");
            out.push((lines.line, bytes, start));
        }
        out
    }

    #[test]
    fn lines_read_in_place_equal_lines_copied_across_reads() {
        let text = b"\xEF\xBB\xBF  # header\r\n1 2 3\r\n\n   \t\n# comment\n  4 5 6  \nx\n\n7 8 9";
        let whole = data_lines(text, 1 << 16);
        let expected: Vec<(u64, Vec<u8>, usize)> = vec![
            (2, b"1 2 3".to_vec(), 0),
            (6, b"4 5 6  ".to_vec(), 2),
            (7, b"x".to_vec(), 0),
            (9, b"7 8 9".to_vec(), 0),
        ];
        assert_eq!(whole, expected);
        // Every buffer size, down to one byte: each line then straddles reads somewhere.
        for capacity in 1..=text.len() + 1 {
            assert_eq!(data_lines(text, capacity), expected, "buffer of {capacity} bytes");
        }
        // A BOM on the first line only, and a first line that is data.
        assert_eq!(
            data_lines(b"\xEF\xBB\xBF1 2\n\xEF\xBB\xBF3\n", 4),
            vec![(1, b"1 2".to_vec(), 3), (2, b"\xEF\xBB\xBF3".to_vec(), 0)]
        );
    }
}
