"""Add rule end-cue's cues to a model saved before it (development tool): re-record
training set T's demonstrations as bench control does (noise 1, steady teacher),
mine khepera.app.control.endcue.end_cues with the model's own discretizer, and
write a copy of the model with them; nothing else of the model changes.
python augment.py MODEL T OUT"""

import sys
import tempfile

from khepera.app import dataset
from khepera.app.control.endcue import end_cues
from khepera.app.recognition import RecognitionModel, split_for_training
from khepera.app.tasks import get_task
from khepera.recording import load_demonstrations

model = RecognitionModel.load(sys.argv[1])
seed = int(sys.argv[2])
task = get_task("lamp")
with tempfile.TemporaryDirectory() as tmp:
    dataset.record_dataset(tmp, seed, recipe=dataset.training_recipe(task), noise=1.0, task=task)
    train_files, _ = split_for_training([tmp])
    demos = load_demonstrations(train_files)
limits = end_cues(demos, model.skills, model.discretizer)
print(sys.argv[1], "end_cues", limits, flush=True)
model.training["control"]["end_cues"] = limits
model.save(sys.argv[3])
