"""Interaction logs in MCAP (DESIGN.md section 5), read and written through the mcap library.

`schema` says what a log holds (topics, encodings, log times, the step schema), `writer` writes and
resumes logs, `index` finds steps in a log (the library's indexes for a complete log, its stream reader
in file order for a killed or damaged one), `reader` decodes steps, `maintenance` recovers and
summarises logs. A step counts only when its record and all frames it announced are present.
"""

from mdarqn_cli.data.logs.maintenance import dataset_info, extent, recover, write_recovered
from mdarqn_cli.data.logs.reader import InteractionLogReader, LoggedStep
from mdarqn_cli.data.logs.schema import (
    CHUNK_SIZE,
    DAY_NS,
    FRAME_NS,
    MAX_STEPS_PER_DAY,
    METADATA_NAME,
    STEP_SCHEMA,
    STEP_TOPIC,
    STEPS_ATTACHMENT,
    TOPICS,
    frame_time_ns,
    validate_record,
)
from mdarqn_cli.data.logs.writer import InteractionLogWriter

__all__ = [
    "CHUNK_SIZE", "DAY_NS", "FRAME_NS", "MAX_STEPS_PER_DAY", "METADATA_NAME", "STEP_SCHEMA", "STEP_TOPIC",
    "STEPS_ATTACHMENT", "TOPICS", "InteractionLogReader", "InteractionLogWriter", "LoggedStep",
    "dataset_info", "extent", "frame_time_ns", "recover", "validate_record", "write_recovered",
]
