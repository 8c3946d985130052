//! A skills file of `praxis pretrain`: its checksum is made right, so the fuzzer reaches
//! the blob and the meta JSON behind it; every input is a file or an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_proto::skills::SkillsFile;

fuzz_target!(|data: &[u8]| {
    let mut bytes = crc32fast_hash(data).to_le_bytes().to_vec();
    bytes.extend_from_slice(data);
    if let Ok(file) = SkillsFile::parse(bytes) {
        for name in ["meta", "decoder", "prior", "obs_norm", "bc_policy"] {
            let _ = file.section(name);
        }
    }
});

fn crc32fast_hash(data: &[u8]) -> u32 {
    crc32fast::hash(data)
}
