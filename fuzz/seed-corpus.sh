#!/usr/bin/env bash
# Seeds fuzz/corpus/<target>/ from real files: a run folder's config.toml, checkpoint
# manifest, state and policy blob, and a skills file.
#   fuzz/seed-corpus.sh RUN_DIR SKILLS_FILE
set -euo pipefail
run_dir=$1 skills=$2
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$here"/corpus/{run_config,weight_blob,skills_file,checkpoint_manifest,policy_blob,actor_state}
cp "$run_dir/config.toml" "$here/corpus/run_config/config.toml"
latest=$run_dir/checkpoints/$(tr -d '\n' < "$run_dir/checkpoints/latest")
cp "$latest/policy.blob" "$here/corpus/weight_blob/policy.blob"
cp "$latest/policy.blob" "$here/corpus/policy_blob/policy.blob"
# The skills target adds the 4-byte checksum itself: the body only.
tail -c +5 "$skills" > "$here/corpus/skills_file/skills.body"
tail -c +5 "$skills" > "$here/corpus/weight_blob/skills.body"
# checkpoint_manifest reads [len(manifest) as one byte][manifest][state]: short files only.
python3 - "$latest" "$here/corpus/checkpoint_manifest/real" <<'PY'
import sys, pathlib
d = pathlib.Path(sys.argv[1])
state = (d / "state.json").read_bytes()
manifest = b'{"files":{"state.json":{"bytes":%d,"crc32":0}}}' % len(state)
pathlib.Path(sys.argv[2]).write_bytes(bytes([len(manifest)]) + manifest + state)
PY
echo "seeded $(find "$here/corpus" -type f | wc -l) files"
