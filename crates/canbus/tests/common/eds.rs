//! A minimal reader of EDS files (CiA 306, INI), independent of the crate's code: the tests
//! that check the shipped EDS against the device use it.

use std::collections::BTreeMap;

/// One declared entry: (index, sub) → (data type, access type, default value text, mappable).
#[derive(Debug, Clone)]
pub struct EdsEntry {
    pub data_type: u16,
    pub access: String,
    pub default: String,
    pub mappable: bool,
}

pub fn parse_int(text: &str) -> u64 {
    let t = text.trim();
    match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16).unwrap(),
        None => t.parse().unwrap(),
    }
}

/// Every `[XXXX]` (a variable) and `[XXXXsubN]` section with its keys.
pub fn eds_entries(text: &str) -> BTreeMap<(u16, u8), EdsEntry> {
    let mut sections: Vec<(String, BTreeMap<String, String>)> = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            sections.push((name.to_string(), BTreeMap::new()));
        } else if let (Some((k, v)), Some((_, keys))) = (line.split_once('='), sections.last_mut())
        {
            keys.insert(k.trim().to_ascii_lowercase(), v.trim().to_string());
        }
    }
    let mut out = BTreeMap::new();
    for (name, keys) in &sections {
        let lower = name.to_ascii_lowercase();
        let (index, sub) = match lower.split_once("sub") {
            Some((i, s)) if i.len() == 4 => (i, Some(s)),
            _ if lower.len() == 4 => (lower.as_str(), None),
            _ => continue,
        };
        let Ok(index) = u16::from_str_radix(index, 16) else {
            continue;
        };
        let sub = match sub {
            Some(s) => u8::from_str_radix(s, 16).unwrap(),
            None => {
                // A variable is declared by its own section; records and arrays by their subs.
                if parse_int(&keys["objecttype"]) != 7 {
                    continue;
                }
                0
            }
        };
        out.insert(
            (index, sub),
            EdsEntry {
                data_type: parse_int(&keys["datatype"]) as u16,
                access: keys["accesstype"].to_ascii_lowercase(),
                default: keys.get("defaultvalue").cloned().unwrap_or_default(),
                mappable: keys.get("pdomapping").map(|v| v.as_str()) == Some("1"),
            },
        );
    }
    out
}

pub fn type_size(data_type: u16) -> u8 {
    match data_type {
        0x0002 | 0x0005 => 1,
        0x0003 | 0x0006 => 2,
        0x0004 | 0x0007 => 4,
        t => panic!("data type 0x{t:04X} not expected in these EDS files"),
    }
}

/// The data type indices `[DummyUsage]` declares usable as dummy mapping entries
/// (`DummyXXXX=1`); CiA 301 lets a master read each one (its length in bits, UNSIGNED32).
pub fn dummy_usage(text: &str) -> Vec<u16> {
    let mut in_section = false;
    let mut out = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_section = line.eq_ignore_ascii_case("[DummyUsage]");
        } else if let (true, Some((k, v))) = (in_section, line.split_once('=')) {
            if v.trim() == "1" {
                let index = k.trim().trim_start_matches("Dummy");
                out.push(u16::from_str_radix(index, 16).unwrap());
            }
        }
    }
    out
}
