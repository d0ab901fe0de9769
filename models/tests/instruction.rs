//! The BERT instruction encoder from a local directory: a tiny randomly initialised BERT and a
//! WordPiece tokenizer written to a temporary folder, as Hugging Face lays one out.

use candle_core::{DType, Device};
use candle_transformers::models::bert::{BertModel, Config};
use flowrt_models::instruction::{InstructionEncoder, InstructionError};
use flowrt_models::weights::TrainableVars;
use tokenizers::Tokenizer;
use tokenizers::models::wordpiece::WordPiece;
use tokenizers::normalizers::BertNormalizer;
use tokenizers::pre_tokenizers::bert::BertPreTokenizer;
use tokenizers::processors::bert::BertProcessing;

const CONFIG: &str = r#"{
  "vocab_size": 16, "hidden_size": 24, "num_hidden_layers": 2, "num_attention_heads": 2,
  "intermediate_size": 48, "hidden_act": "gelu", "hidden_dropout_prob": 0.0,
  "max_position_embeddings": 32, "type_vocab_size": 2, "initializer_range": 0.02,
  "layer_norm_eps": 1e-12, "pad_token_id": 0, "classifier_dropout": null, "model_type": "bert"
}"#;

const VOCAB: [&str; 16] = [
    "[PAD]", "[UNK]", "[CLS]", "[SEP]", "push", "the", "black", "box", "to", "left", "right",
    "red", "blue", "point", "wipe", "##s",
];

fn write_bert(dir: &std::path::Path) {
    std::fs::write(dir.join("config.json"), CONFIG).unwrap();
    let config: Config = serde_json::from_str(CONFIG).unwrap();
    let vars = TrainableVars::new(9);
    BertModel::load(vars.var_builder(DType::F32, &Device::Cpu), &config).unwrap();
    vars.save(dir.join("model.safetensors")).unwrap();

    let vocab = dir.join("vocab.txt");
    std::fs::write(&vocab, VOCAB.join("\n")).unwrap();
    let wp = WordPiece::from_file(vocab.to_str().unwrap())
        .unk_token("[UNK]".into())
        .build()
        .unwrap();
    let mut tok = Tokenizer::new(wp);
    tok.with_normalizer(Some(BertNormalizer::default()))
        .unwrap();
    tok.with_pre_tokenizer(Some(BertPreTokenizer));
    tok.with_post_processor(Some(BertProcessing::new(
        ("[SEP]".into(), 3),
        ("[CLS]".into(), 2),
    )));
    tok.save(dir.join("tokenizer.json"), false).unwrap();
}

#[test]
fn bert_directory_gives_mean_pooled_embeddings() {
    let dir = tempfile::tempdir().unwrap();
    write_bert(dir.path());
    let enc = InstructionEncoder::from_bert_dir(dir.path(), &Device::Cpu).unwrap();
    assert_eq!(enc.dim(), 24);
    let v = |s: &str| {
        enc.embed(s)
            .unwrap()
            .squeeze(0)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let left = v("Push the black box to the LEFT red point");
    assert_eq!(left.len(), 24);
    assert_eq!(
        left,
        v("push the black box to the left red point"),
        "BERT lower-cases"
    );
    let right = v("push the black box to the right blue point");
    let diff: f32 = left.iter().zip(&right).map(|(a, b)| (a - b).abs()).sum();
    assert!(diff > 1e-3, "different instructions must embed differently");
    assert!(
        enc.embed("an instruction of unknown words").is_ok(),
        "unknown words map to [UNK]"
    );
}

#[test]
fn a_hugging_face_checkpoint_with_the_bert_prefix_loads_the_same_model() {
    let dir = tempfile::tempdir().unwrap();
    write_bert(dir.path());
    let plain = InstructionEncoder::from_bert_dir(dir.path(), &Device::Cpu).unwrap();
    let path = dir.path().join("model.safetensors");
    let tensors = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
    let prefixed = tensors
        .into_iter()
        .map(|(k, v)| (format!("bert.{k}"), v))
        .collect();
    flowrt_models::weights::save(&prefixed, &path).unwrap();
    let hf = InstructionEncoder::from_bert_dir(dir.path(), &Device::Cpu).unwrap();
    let text = "wipe the red point";
    let (a, b) = (plain.embed(text).unwrap(), hf.embed(text).unwrap());
    assert_eq!(a.to_vec2::<f32>().unwrap(), b.to_vec2::<f32>().unwrap());
}

#[test]
fn a_missing_bert_file_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    write_bert(dir.path());
    std::fs::remove_file(dir.path().join("tokenizer.json")).unwrap();
    let err = InstructionEncoder::from_bert_dir(dir.path(), &Device::Cpu)
        .err()
        .unwrap();
    assert!(matches!(err, InstructionError::Tokenizer { .. }));
    assert!(err.to_string().contains("tokenizer.json"), "{err}");
}
