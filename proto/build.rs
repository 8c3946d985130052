//! Compiles `praxis/v1/*.proto` with the vendored protoc, so no system protoc is needed,
//! writes the file-descriptor set that the reflection service serves, and generates the
//! run config's sections from it (`sections.rs`, see [`sections`]).

use std::path::PathBuf;

use prost::Message;

fn prost_build_config() -> Result<tonic_prost_build::Config, Box<dyn std::error::Error>> {
    let mut config = tonic_prost_build::Config::new();
    config.protoc_executable(protoc_bin_vendored::protoc_bin_path()?);
    Ok(config)
}

const CONTROL: &str = "praxis/v1/control.proto";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    let descriptor = out.join("praxis_descriptor.bin");
    // The section messages (`@section`, and EnvOverrides) are also the tables of spec
    // files, so they deserialise from TOML; RunSpec is a spec file's top level.
    let text = std::fs::read_to_string(CONTROL)?;
    let mut builder = tonic_prost_build::configure()
        .type_attribute("praxis.v1.RunSpec", "#[derive(serde::Deserialize)] #[serde(default)]")
        .type_attribute("praxis.v1.EnvOverrides", "#[derive(serde::Deserialize)]")
        .type_attribute("praxis.v1.EnvRandomize", "#[derive(serde::Deserialize)] #[serde(default)]");
    for name in sections::marked_messages(&text) {
        builder = builder.type_attribute(format!("praxis.v1.{name}"), "#[derive(serde::Deserialize)]");
    }
    builder.file_descriptor_set_path(&descriptor).compile_with_config(
        prost_build_config()?,
        &[CONTROL, "praxis/v1/bench.proto"],
        &["."],
    )?;
    let set = prost_types::FileDescriptorSet::decode(std::fs::read(&descriptor)?.as_slice())?;
    let file = set.file.iter().find(|f| f.name() == CONTROL).ok_or("control.proto is not in the descriptor set")?;
    std::fs::write(out.join("sections.rs"), sections::generate(file)?)?;
    // TensorBoard's event records: messages only, no service.
    prost_build_config()?.compile_protos(&["tensorboard/event.proto"], &["."])?;
    println!("cargo:rerun-if-changed=praxis/v1");
    println!("cargo:rerun-if-changed=tensorboard");
    Ok(())
}

/// The run config's sections, generated from the `.proto` messages that declare them.
///
/// A message whose leading comment has a line `@section RustName` is one section of the
/// run config: `RustName` is generated with one field per message field, in declaration
/// order, of the field's type (`double` f64, `uint32` u32, `uint64` u64, `bool`, or the
/// name type of `@type T`, which travels as its string), the field's comment as its doc,
/// `@default V` as its default and `@range [a, b]` (or `(a, b]`) as its check. The RunSpec
/// fields of section messages are the run config's sections, under the same names. So a
/// section is declared once, in `control.proto`, and reaches gRPC (with reflection), spec
/// files, `--set` and `config.toml` with no copy of its field list anywhere.
mod sections {
    use std::fmt::Write;

    use prost_types::field_descriptor_proto::Type;
    use prost_types::{DescriptorProto, FileDescriptorProto};

    type Error = Box<dyn std::error::Error>;

    /// Names of the messages marked `@section` in the proto text (before it is compiled:
    /// they get serde attributes).
    pub fn marked_messages(text: &str) -> Vec<String> {
        let mut marked = false;
        let mut names = Vec::new();
        for line in text.lines().map(str::trim) {
            if line.starts_with("// @section ") {
                marked = true;
            } else if let Some(rest) = line.strip_prefix("message ") {
                if marked {
                    names.push(rest.split_whitespace().next().unwrap_or_default().to_string());
                }
                marked = false;
            } else if !line.starts_with("//") {
                marked = false;
            }
        }
        names
    }

    /// The leading comment of the element at `path` of `file`.
    fn comment(file: &FileDescriptorProto, path: &[i32]) -> String {
        file.source_code_info
            .as_ref()
            .and_then(|info| info.location.iter().find(|l| l.path == path))
            .map(|l| l.leading_comments().to_string())
            .unwrap_or_default()
    }

    /// A comment's text lines and its `@key value` annotations.
    fn parse_comment(text: &str) -> (Vec<String>, Vec<(String, String)>) {
        let (mut doc, mut notes) = (Vec::new(), Vec::new());
        for line in text.lines() {
            let line = line.trim();
            if line.starts_with('@') {
                for part in line.split('@').filter(|p| !p.trim().is_empty()) {
                    let (key, value) = part.trim().split_once(' ').unwrap_or((part.trim(), ""));
                    notes.push((key.to_string(), value.trim().to_string()));
                }
            } else {
                doc.push(line.to_string());
            }
        }
        while doc.last().is_some_and(|l| l.is_empty()) {
            doc.pop();
        }
        (doc, notes)
    }

    fn note<'a>(notes: &'a [(String, String)], key: &str) -> Option<&'a str> {
        notes.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    fn doc_lines(out: &mut String, indent: &str, doc: &[String]) {
        for line in doc {
            let _ = writeln!(out, "{indent}///{}{line}", if line.is_empty() { "" } else { " " });
        }
    }

    struct Field {
        name: String,
        doc: Vec<String>,
        /// The Rust type, and whether it is a name type carried as a string.
        ty: String,
        named: bool,
        default: String,
        range: Option<(String, String, bool)>,
    }

    struct Section {
        message: String,
        rust: String,
        doc: Vec<String>,
        fields: Vec<Field>,
    }

    fn section(file: &FileDescriptorProto, index: usize, message: &DescriptorProto) -> Result<Option<Section>, Error> {
        let (doc, notes) = parse_comment(&comment(file, &[4, index as i32]));
        let Some(rust) = note(&notes, "section") else { return Ok(None) };
        let mut fields = Vec::new();
        for (i, field) in message.field.iter().enumerate() {
            let (doc, notes) = parse_comment(&comment(file, &[4, index as i32, 2, i as i32]));
            let name = field.name().to_string();
            let what = format!("{}.{name}", message.name());
            if field.proto3_optional != Some(true) {
                return Err(format!("{what}: a section field is `optional` (unset keeps the default)").into());
            }
            let (ty, named) = match (field.r#type(), note(&notes, "type")) {
                (Type::String, Some(t)) => (t.to_string(), true),
                (Type::Double, None) => ("f64".into(), false),
                (Type::Uint32, None) => ("u32".into(), false),
                (Type::Uint64, None) => ("u64".into(), false),
                (Type::Bool, None) => ("bool".into(), false),
                (other, t) => return Err(format!("{what}: {other:?} with @type {t:?} is not a section field type").into()),
            };
            let default = note(&notes, "default").ok_or_else(|| format!("{what}: no @default"))?;
            let default = match ty.as_str() {
                _ if named => format!("{default:?}.parse().expect(\"{what}'s @default should be a known name\")"),
                "bool" => default.to_string(),
                _ => format!("{default}_{ty}"),
            };
            let range = match note(&notes, "range") {
                None => None,
                Some(r) => {
                    let open_low = r.starts_with('(');
                    let inner = r.trim_start_matches(['(', '[']).trim_end_matches(']');
                    let (low, high) = inner.split_once(',').ok_or_else(|| format!("{what}: @range {r} is not [a, b] or (a, b]"))?;
                    Some((low.trim().to_string(), high.trim().to_string(), open_low))
                }
            };
            fields.push(Field { name, doc, ty, named, default, range });
        }
        Ok(Some(Section { message: message.name().to_string(), rust: rust.to_string(), doc, fields }))
    }

    /// The Rust source of every section of `file`, and of the run config's sections.
    pub fn generate(file: &FileDescriptorProto) -> Result<String, Error> {
        let mut sections = Vec::new();
        for (index, message) in file.message_type.iter().enumerate() {
            if let Some(section) = section(file, index, message)? {
                sections.push(section);
            }
        }
        let mut out = String::from("// Generated by proto/build.rs from praxis/v1/control.proto: edit the .proto.\n\n");
        for s in &sections {
            section_code(&mut out, s);
        }
        run_config_code(&mut out, file, &sections)?;
        Ok(out)
    }

    /// The run config's sections: its struct's macro, `SECTIONS`, and the conversions of
    /// every section to and from a `RunSpec`.
    fn run_config_code(out: &mut String, file: &FileDescriptorProto, sections: &[Section]) -> Result<(), Error> {
        // The RunSpec fields of section messages: the run config's sections.
        let spec_index = file.message_type.iter().position(|m| m.name() == "RunSpec").ok_or("no RunSpec message")?;
        let spec = &file.message_type[spec_index];
        let mut members = Vec::new();
        for (i, field) in spec.field.iter().enumerate() {
            let type_name = field.type_name().rsplit('.').next().unwrap_or_default();
            if let Some(s) = sections.iter().find(|s| s.message == type_name) {
                let (doc, _) = parse_comment(&comment(file, &[4, spec_index as i32, 2, i as i32]));
                members.push((field.name().to_string(), s.rust.clone(), doc));
            }
        }
        // The run config's struct: the fields written with `run_config!`, then the sections.
        out.push_str(
            "/// Declares the run config: its own fields (`field: Type = default,`), then every section.\nmacro_rules! run_config {\n",
        );
        out.push_str(
            "    ($(#[$meta:meta])* pub struct RunConfig { $($(#[$fmeta:meta])* pub $field:ident : $ty:ty = $default:expr,)* }) => {\n",
        );
        out.push_str("        $(#[$meta])*\n        pub struct RunConfig {\n            $($(#[$fmeta])* pub $field: $ty,)*\n");
        for (name, rust, doc) in &members {
            doc_lines(out, "            ", doc);
            let _ = writeln!(out, "            #[serde(default)]\n            pub {name}: {rust},");
        }
        out.push_str("        }\n\n        impl Default for RunConfig {\n            fn default() -> Self {\n                Self { $($field: $default,)*");
        for (name, _, _) in &members {
            let _ = write!(out, " {name}: Default::default(),");
        }
        out.push_str(" }\n            }\n        }\n    };\n}\n\n");
        out.push_str("/// The names of the run config's sections, in RunSpec order.\npub const SECTIONS: &[&str] = &[");
        for (name, _, _) in &members {
            let _ = write!(out, "{name:?}, ");
        }
        out.push_str("];\n\nimpl RunConfig {\n");
        out.push_str("    /// Applies every section a spec sets over this config's.\n    pub fn apply_sections(&mut self, spec: &crate::grpc::RunSpec, errors: &mut Vec<FieldError>) {\n");
        for (name, _, _) in &members {
            let _ = writeln!(
                out,
                "        if let Some(o) = &spec.{name} {{\n            self.{name} = std::mem::take(&mut self.{name}).overridden_by(o, {name:?}, errors);\n        }}"
            );
        }
        out.push_str("    }\n\n    /// Writes every section, fully set, into `spec`.\n    pub fn write_sections(&self, spec: &mut crate::grpc::RunSpec) {\n");
        for (name, _, _) in &members {
            let _ = writeln!(out, "        spec.{name} = Some(self.{name}.to_overrides());");
        }
        out.push_str(
            "    }\n\n    /// Every section's declared ranges.\n    pub(super) fn check_section_ranges(&self, c: &mut Checker) {\n",
        );
        for (name, _, _) in &members {
            let _ = writeln!(out, "        self.{name}.check_ranges({name:?}, c);");
        }
        out.push_str("    }\n\n    /// Every section at its declared defaults.\n    pub(super) fn reset_sections(&mut self) {\n");
        for (name, _, _) in &members {
            let _ = writeln!(out, "        self.{name} = Default::default();");
        }
        out.push_str("    }\n}\n\n");
        out.push_str(
            "/// Every section field `spec` sets, as (section, field, value as written).\npub fn spec_overrides(spec: &crate::grpc::RunSpec) -> Vec<(&'static str, &'static str, String)> {\n    let mut out = Vec::new();\n",
        );
        for (name, rust, _) in &members {
            let _ = writeln!(
                out,
                "    if let Some(o) = &spec.{name} {{\n        out.extend({rust}::set_fields(o).into_iter().map(|(field, value)| ({name:?}, field, value)));\n    }}"
            );
        }
        out.push_str("    out\n}\n\n");
        out.push_str(
            "/// Unsets every section field of `spec` that `keep(section, field)` refuses, and a\n/// section left with none.\npub fn retain_overrides(spec: &mut crate::grpc::RunSpec, keep: impl Fn(&str, &str) -> bool) {\n",
        );
        for (name, rust, _) in &members {
            let _ = writeln!(
                out,
                "    if let Some(o) = spec.{name}.as_mut() {{\n        {rust}::retain(o, |field| keep({name:?}, field));\n        if {rust}::set_fields(o).is_empty() {{\n            spec.{name} = None;\n        }}\n    }}"
            );
        }
        out.push_str("}\n");
        Ok(())
    }

    /// One section's struct, its `Default`, its overrides and its range checks.
    fn section_code(out: &mut String, s: &Section) {
        doc_lines(out, "", &s.doc);
        let _ = writeln!(out, "#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]");
        let _ = writeln!(out, "#[serde(deny_unknown_fields, default)]\npub struct {} {{", s.rust);
        for f in &s.fields {
            doc_lines(out, "    ", &f.doc);
            let _ = writeln!(out, "    pub {}: {},", f.name, f.ty);
        }
        let _ = writeln!(out, "}}\n\nimpl Default for {} {{\n    fn default() -> Self {{\n        Self {{", s.rust);
        for f in &s.fields {
            let _ = writeln!(out, "            {}: {},", f.name, f.default);
        }
        let _ = writeln!(out, "        }}\n    }}\n}}\n\nimpl {} {{", s.rust);
        let _ = writeln!(
            out,
            "    /// Each field `overrides` sets replaces this one's; a name that is not known is an\n    /// error of `<section>.<field>`."
        );
        let _ = writeln!(
            out,
            "    pub fn overridden_by(mut self, overrides: &crate::grpc::{}, section: &str, errors: &mut Vec<FieldError>) -> Self {{",
            s.message
        );
        for f in &s.fields {
            if f.named {
                let _ = writeln!(
                    out,
                    "        if let Some(v) = &overrides.{0} {{\n            match v.parse::<{1}>() {{\n                Ok(v) => self.{0} = v,\n                Err(e) => errors.push(FieldError {{ field: format!(\"{{section}}.{0}\"), value: format!(\"{{v:?}}\"), reason: format!(\"unknown; known: {{}}\", e.known) }}),\n            }}\n        }}",
                    f.name, f.ty
                );
            } else {
                let _ = writeln!(out, "        if let Some(v) = overrides.{0} {{\n            self.{0} = v;\n        }}", f.name);
            }
        }
        let _ = writeln!(out, "        let _ = (section, errors);\n        self\n    }}\n");
        let _ = writeln!(
            out,
            "    /// The fields `overrides` sets, with their values as written.\n    pub fn set_fields(overrides: &crate::grpc::{}) -> Vec<(&'static str, String)> {{\n        let mut set = Vec::new();",
            s.message
        );
        for f in &s.fields {
            let _ = writeln!(
                out,
                "        if let Some(v) = &overrides.{0} {{\n            set.push(({0:?}, format!(\"{{v:?}}\")));\n        }}",
                f.name
            );
        }
        let _ = writeln!(out, "        set\n    }}\n");
        let _ = writeln!(
            out,
            "    /// Unsets every field of `overrides` that `keep` refuses.\n    pub fn retain(overrides: &mut crate::grpc::{}, keep: impl Fn(&str) -> bool) {{",
            s.message
        );
        for f in &s.fields {
            let _ = writeln!(out, "        if !keep({0:?}) {{\n            overrides.{0} = None;\n        }}", f.name);
        }
        let _ = writeln!(out, "    }}\n");
        let _ = writeln!(
            out,
            "    /// Every field as set, for a resolved spec.\n    pub fn to_overrides(&self) -> crate::grpc::{} {{\n        crate::grpc::{} {{",
            s.message, s.message
        );
        for f in &s.fields {
            let value = if f.named { format!("Some(self.{}.to_string())", f.name) } else { format!("Some(self.{})", f.name) };
            let _ = writeln!(out, "            {}: {value},", f.name);
        }
        let _ = writeln!(out, "        }}\n    }}\n");
        let _ = writeln!(
            out,
            "    /// The declared ranges, each failure named `<section>.<field>`.\n    pub(super) fn check_ranges(&self, section: &str, c: &mut Checker) {{"
        );
        for f in &s.fields {
            let Some((low, high, open_low)) = &f.range else { continue };
            let _ = match f.ty.as_str() {
                "f64" => writeln!(
                    out,
                    "        c.range_f64(&format!(\"{{section}}.{0}\"), self.{0}, {low}_f64, {high}_f64, {open_low});",
                    f.name
                ),
                "u64" => writeln!(out, "        c.range_u64(&format!(\"{{section}}.{0}\"), self.{0}, {low}, {high});", f.name),
                _ => writeln!(out, "        c.range_u64(&format!(\"{{section}}.{0}\"), u64::from(self.{0}), {low}, {high});", f.name),
            };
        }
        let _ = writeln!(out, "        let _ = (section, c);\n    }}\n}}\n");
    }
}
