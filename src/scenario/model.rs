//! Model files of any system behind one type: the typed file of the system
//! behind a trait object, written back byte for byte as it was trained.

use super::*;

/// The typed model file of a system, behind a trait object: what every
/// system's model has ([`ModelFile`] of the system's obstacle type).
pub trait ModelData: Send + Sync + Debug {
    /// The file as pretty JSON (the bytes `feasible train` writes).
    fn to_json(&self) -> Result<String, ModelError>;
    /// The training table.
    fn table(&self) -> &[IterationRow];
    /// The final evaluation.
    fn evaluation(&self) -> &Evaluation;
    /// Feature names.
    fn features(&self) -> &[String];
    /// The hypersurfaces whose rows the QP uses.
    fn hypersurfaces(&self) -> Vec<Hypersurface>;
    /// The learning settings it was trained with.
    fn settings(&self) -> &LearnSettings;
    /// Label horizon it was trained at.
    fn horizon(&self) -> usize;
    /// The scenario it was trained on.
    fn scenario(&self) -> &str;
    /// The training seed.
    fn seed(&self) -> u64;
    /// The typed file, for its system to downcast.
    fn as_any(&self) -> &dyn Any;
}

impl<T> ModelData for ModelFile<T>
where
    T: Serialize + DeserializeOwned + Debug + Send + Sync + 'static,
{
    fn to_json(&self) -> Result<String, ModelError> {
        ModelFile::to_json(self)
    }
    fn table(&self) -> &[IterationRow] {
        &self.table
    }
    fn evaluation(&self) -> &Evaluation {
        &self.evaluation
    }
    fn features(&self) -> &[String] {
        &self.features
    }
    fn hypersurfaces(&self) -> Vec<Hypersurface> {
        ModelFile::hypersurfaces(self)
    }
    fn settings(&self) -> &LearnSettings {
        &self.settings
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn scenario(&self) -> &str {
        &self.scenario
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// A model file of any registered system: its registry row and the typed file.
#[derive(Clone, Debug)]
pub struct Model {
    entry: &'static SystemEntry,
    file: Arc<dyn ModelData>,
}

impl Model {
    /// The model `file` of the system of `entry`.
    pub fn new<T>(entry: &'static SystemEntry, file: ModelFile<T>) -> Self
    where
        T: Serialize + DeserializeOwned + Debug + Send + Sync + 'static,
    {
        Self {
            entry,
            file: Arc::new(file),
        }
    }

    /// The typed file, when it is a `ModelFile<T>` (its system's obstacle type `T`).
    pub fn file<T: 'static>(&self) -> Option<&ModelFile<T>> {
        self.file.as_any().downcast_ref()
    }

    /// Its system's registry key.
    pub fn system(&self) -> &'static str {
        self.entry.key
    }
    /// What kind of model it is, for messages ("a robot model").
    pub fn kind(&self) -> &'static str {
        self.entry.model_kind
    }
    /// The short tag of its kind ("robot", "car", "acc").
    pub fn tag(&self) -> &'static str {
        self.entry.model_tag
    }
    /// The file as pretty JSON.
    pub fn to_json(&self) -> Result<String, ModelError> {
        self.file.to_json()
    }
    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), AppError> {
        let json = self.to_json()?;
        crate::io::write_atomic(path, json.as_bytes()).map_err(|e| AppError::Input(e.to_string()))
    }
    /// The training table.
    pub fn table(&self) -> &[IterationRow] {
        self.file.table()
    }
    /// The final evaluation.
    pub fn evaluation(&self) -> &Evaluation {
        self.file.evaluation()
    }
    /// Feature names.
    pub fn features(&self) -> &[String] {
        self.file.features()
    }
    /// The hypersurfaces whose rows the QP uses.
    pub fn hypersurfaces(&self) -> Vec<Hypersurface> {
        self.file.hypersurfaces()
    }
    /// The learning settings it was trained with.
    pub fn settings(&self) -> &LearnSettings {
        self.file.settings()
    }
    /// Label horizon it was trained at.
    pub fn horizon(&self) -> usize {
        self.file.horizon()
    }
    /// The scenario it was trained on.
    pub fn scenario(&self) -> &str {
        self.file.scenario()
    }
    /// The training seed.
    pub fn seed(&self) -> u64 {
        self.file.seed()
    }
}

/// The typed file of `model`, or the error that it is not the model `needed`
/// says (`"scenario `x` needs an ACC model"`).
pub fn typed_model<'a, T: 'static>(
    model: &'a Model,
    needed: &str,
) -> Result<&'a ModelFile<T>, AppError> {
    model
        .file::<T>()
        .ok_or_else(|| AppError::Input(format!("the model is {}; {needed}", model.kind())))
}

/// One iteration's first batch of robot samples with their labels.
pub type LabelledBatch = Vec<([f64; 4], i8)>;

/// What `train` produced.
pub struct TrainedModel {
    /// The model file.
    pub model: Model,
    /// The first batch of each iteration (robot scenarios, for the Fig. 5 scatter).
    pub samples: Option<Vec<LabelledBatch>>,
    /// The name of the feature map used.
    pub features: String,
}
