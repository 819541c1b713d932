//! `tf.train.Example` (TensorFlow's `example.proto` and `feature.proto`, declared by hand
//! with their field numbers so no protoc or build script is needed) and TFRecord framing.

use std::collections::BTreeMap;

/// `tensorflow.Example`: one record of a shard, here one episode.
#[derive(Clone, PartialEq, prost::Message)]
pub(crate) struct Example {
    /// Field 1.
    #[prost(message, optional, tag = "1")]
    pub features: Option<Features>,
}

/// `tensorflow.Features`: name → feature. A `BTreeMap` so equal episodes encode to equal
/// bytes (protobuf maps are unordered; TensorFlow accepts any order).
#[derive(Clone, PartialEq, prost::Message)]
pub(crate) struct Features {
    /// Field 1.
    #[prost(btree_map = "string, message", tag = "1")]
    pub feature: BTreeMap<String, Feature>,
}

/// `tensorflow.Feature`: one of three lists.
#[derive(Clone, PartialEq, prost::Message)]
pub(crate) struct Feature {
    /// The `kind` oneof.
    #[prost(oneof = "Kind", tags = "1, 2, 3")]
    pub kind: Option<Kind>,
}

/// The `kind` oneof of `tensorflow.Feature`.
#[derive(Clone, PartialEq, prost::Oneof)]
pub(crate) enum Kind {
    /// `bytes_list`, field 1.
    #[prost(message, tag = "1")]
    Bytes(BytesList),
    /// `float_list`, field 2.
    #[prost(message, tag = "2")]
    Floats(FloatList),
    /// `int64_list`, field 3.
    #[prost(message, tag = "3")]
    Ints(Int64List),
}

/// `tensorflow.BytesList`.
#[derive(Clone, PartialEq, prost::Message)]
pub(crate) struct BytesList {
    /// Field 1.
    #[prost(bytes = "vec", repeated, tag = "1")]
    pub value: Vec<Vec<u8>>,
}

/// `tensorflow.FloatList` (packed, as proto3 repeated scalars are by default).
#[derive(Clone, PartialEq, prost::Message)]
pub(crate) struct FloatList {
    /// Field 1.
    #[prost(float, repeated, tag = "1")]
    pub value: Vec<f32>,
}

/// `tensorflow.Int64List` (packed).
#[derive(Clone, PartialEq, prost::Message)]
pub(crate) struct Int64List {
    /// Field 1.
    #[prost(int64, repeated, tag = "1")]
    pub value: Vec<i64>,
}

impl Feature {
    pub(crate) fn bytes(value: Vec<Vec<u8>>) -> Feature {
        Feature {
            kind: Some(Kind::Bytes(BytesList { value })),
        }
    }

    pub(crate) fn floats(value: Vec<f32>) -> Feature {
        Feature {
            kind: Some(Kind::Floats(FloatList { value })),
        }
    }

    pub(crate) fn ints(value: Vec<i64>) -> Feature {
        Feature {
            kind: Some(Kind::Ints(Int64List { value })),
        }
    }
}

/// TFRecord's checksum: CRC-32C, rotated and offset so that a CRC computed over data that
/// itself holds CRCs does not degenerate.
pub(crate) fn masked_crc(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Bytes of framing around each record: length, its CRC, and the data's CRC.
pub(crate) const FRAME_OVERHEAD: u64 = 8 + 4 + 4;

/// One TFRecord: `u64` length (little-endian), masked CRC of those 8 bytes, the data,
/// masked CRC of the data.
pub(crate) fn frame(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + FRAME_OVERHEAD as usize);
    let length = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&length);
    out.extend_from_slice(&masked_crc(&length).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message as _;

    #[test]
    fn crc32c_and_its_mask_match_known_values() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        // ((0xE3069283 >> 15) | (0xE3069283 << 17)) + 0xA282EAD8, modulo 2^32.
        assert_eq!(masked_crc(b"123456789"), 0xC78A_B0E5);
        // The length field of an empty record, as TensorFlow's writer frames it.
        assert_eq!(masked_crc(&[0u8; 8]), 0x0798_0329);
    }

    #[test]
    fn an_example_encodes_as_tensorflow_does() {
        // Hand-encoded `Example{features{feature{key:"a" value{int64_list{value:[1]}}}}}`.
        let mut features = BTreeMap::new();
        features.insert("a".to_string(), Feature::ints(vec![1]));
        let example = Example {
            features: Some(Features { feature: features }),
        };
        let bytes = example.encode_to_vec();
        let expected = [
            0x0a, 0x0c, // Example.features, 12 bytes
            0x0a, 0x0a, // Features.feature map entry, 10 bytes
            0x0a, 0x01, b'a', // key
            0x12, 0x05, // value: Feature, 5 bytes
            0x1a, 0x03, // Feature.int64_list, 3 bytes
            0x0a, 0x01, 0x01, // Int64List.value packed: [1]
        ];
        assert_eq!(bytes, expected);
        assert_eq!(Example::decode(bytes.as_slice()).unwrap(), example);
    }
}
