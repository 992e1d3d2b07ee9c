//! `#[serde(with = "crate::bytes")]` for a `Vec<u8>` field: written as one byte string,
//! read from a byte string or a sequence of numbers. In postcard both are the length, then
//! the bytes, so the wire does not change; only the byte-by-byte loop goes (a raw camera
//! frame is 0.9 MB). In JSON it stays an array of numbers.

use serde::de::{SeqAccess, Visitor};
use serde::{Deserializer, Serializer};

/// Write `data` as one byte string.
pub(crate) fn serialize<S: Serializer>(data: &[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_bytes(data)
}

/// Read a byte string (or a sequence of `u8`).
pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
    d.deserialize_byte_buf(BytesVisitor)
}

struct BytesVisitor;

impl<'de> Visitor<'de> for BytesVisitor {
    type Value = Vec<u8>;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("bytes")
    }

    fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
        Ok(v.to_vec())
    }

    fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
        Ok(v)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
        // The size hint is the sender's claim: capped, so a forged length allocates nothing
        // the bytes do not back.
        let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(4096));
        while let Some(b) = seq.next_element::<u8>()? {
            v.push(b);
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design

    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize, PartialEq, Debug)]
    struct AsSeq {
        a: u16,
        data: Vec<u8>,
        z: u8,
    }

    #[derive(Serialize, Deserialize, PartialEq, Debug)]
    struct AsBytes {
        a: u16,
        #[serde(with = "crate::bytes")]
        data: Vec<u8>,
        z: u8,
    }

    #[test]
    fn the_wire_is_that_of_a_sequence_of_u8() {
        for n in [0usize, 1, 127, 128, 300, 70_000] {
            let data: Vec<u8> = (0..n).map(|i| (i * 7 % 251) as u8).collect();
            let seq = postcard::to_allocvec(&AsSeq { a: 9, data: data.clone(), z: 3 }).unwrap();
            let bytes = postcard::to_allocvec(&AsBytes { a: 9, data: data.clone(), z: 3 }).unwrap();
            assert_eq!(seq, bytes, "{n} bytes");
            let back: AsBytes = postcard::from_bytes(&seq).unwrap();
            assert_eq!(back.data, data);
            let old: AsSeq = postcard::from_bytes(&bytes).unwrap();
            assert_eq!(old.data, data);
        }
    }

    #[test]
    fn json_keeps_an_array_of_numbers() {
        let v = AsBytes { a: 1, data: vec![1, 2, 255], z: 0 };
        let j = serde_json::to_string(&v).unwrap();
        assert_eq!(j, r#"{"a":1,"data":[1,2,255],"z":0}"#);
        assert_eq!(serde_json::from_str::<AsBytes>(&j).unwrap(), v);
        assert!(serde_json::from_str::<AsBytes>(r#"{"a":1,"data":[1,256],"z":0}"#).is_err());
    }

    #[test]
    fn a_length_past_the_end_is_refused() {
        let mut b = postcard::to_allocvec(&AsBytes { a: 1, data: vec![5; 10], z: 0 }).unwrap();
        b.truncate(8);
        assert!(postcard::from_bytes::<AsBytes>(&b).is_err());
    }

    #[test]
    fn encode_into_writes_what_encode_does_in_the_length_it_counts() {
        let img =
            crate::CameraImage::new(7, "cam", crate::ImageEncoding::Rgb8, [4, 3], (0..36).map(|i| i as u8).collect());
        let want = crate::encode(&img);
        assert_eq!(crate::encoded_len(&img), want.len());
        let mut buf = vec![0u8; want.len()];
        assert_eq!(crate::encode_into(&img, &mut buf), Some(want.len()));
        assert_eq!(buf, want);
        assert_eq!(crate::encode_into(&img, &mut buf[..want.len() - 1]), None, "too short");
        assert_eq!(crate::decode::<crate::CameraImage>(&buf).unwrap(), img);
    }
}
