"""Rebuild the pitch-group MLLR transforms in interaction/speech/adapt/ (not run by make).

Each group's enrolment voices (espeak-ng voices that `shelfmate eval speech` and its
held-out voices do not use) read the 50 sentences of adapt/enrolment_sentences.txt; the
recordings are prepared exactly as stt.py prepares audio (16 kHz, noise floor), turned
into features at the group's vocal-tract-length warp, force-aligned against the
pocketsphinx en-us model (sphinxtrain `bw`) and solved for one global MLLR mean
transform (`mllr_solve`). The same recipe on one person's own reading of the sentences
is speaker enrolment.

Needs Debian's sphinxtrain, sphinxbase-utils and pocketsphinx packages (the project's
run time does not). Usage: python scripts/speech_adapt.py [--work DIR]
"""

from __future__ import annotations

import argparse
import shutil
import struct
import subprocess
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pocketsphinx

from interaction.speech.audio import add_noise_floor, read_wav, resample, write_wav
from interaction.speech.stt import PITCH_GROUPS
from interaction.speech.tts import TtsConfig, TtsWorker

ADAPT = Path(__file__).resolve().parents[1] / "interaction" / "speech" / "adapt"
SPHINXTRAIN = Path("/usr/lib/sphinxtrain")
VOICES = {
    "low": "m1@130 m2@175 m5@160 m4@150 m6@185 m7@140 Michael@165 benjamin@200",
    "high": "f1@150 f4@185 f5@200 belinda@140 linda@165 anika@175 Annie@155 aunty@190",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path("out/speech-adapt"))
    args = ap.parse_args()
    model = _model_copy(args.work / "en-us")
    sentences = (ADAPT / "enrolment_sentences.txt").read_text().split("\n")
    for group, settings in PITCH_GROUPS.items():
        work = args.work / group
        _record(work, VOICES[group].split(), [s for s in sentences if s.strip()])
        out = _mllr(work, model, settings["warp_params"])
        shutil.copy(out, ADAPT / settings["mllr"])
        print(f"{group}: warp {settings['warp_params']} -> {ADAPT / settings['mllr']}")


def _model_copy(dest: Path) -> Path:
    """The wheel's en-us model plus what bw needs and the wheel lacks (text mdef, mixw)."""
    src = Path(pocketsphinx.get_model_path()) / "en-us"  # en-us/ and the dictionary
    if not dest.exists():
        shutil.copytree(src / "en-us", dest)
        shutil.copy(src / "cmudict-en-us.dict", dest / "dict")
        _run(["pocketsphinx_mdef_convert", "-text", str(dest / "mdef"), str(dest / "mdef.txt")])
        _sendump_to_mixw(dest / "sendump", dest / "mixture_weights")
    return dest


def _record(work: Path, voices: list[str], sentences: list[str]) -> None:
    work.mkdir(parents=True, exist_ok=True)
    ids, trans = [], []
    for vi, spec in enumerate(voices):
        name, _, wpm = spec.partition("@")
        with TtsWorker(TtsConfig(voice=f"gmw/en-us+{name}", rate_wpm=int(wpm))) as tts:
            for si, text in enumerate(sentences):
                fid = f"v{vi}_s{si:02d}"
                x, rate = read_wav(tts.synthesize(text, work / f"raw_{fid}.wav"))
                write_wav(work / f"{fid}.wav", add_noise_floor(resample(x, rate)), 16000)
                ids.append(fid)
                trans.append(f"<s> {text} </s> ({fid})")
    (work / "ids").write_text("\n".join(ids) + "\n")
    (work / "trans").write_text("\n".join(trans) + "\n")


def _mllr(work: Path, model: Path, warp: str) -> Path:
    m, w = str(model), str(work)
    _run(["sphinx_fe", "-argfile", f"{m}/feat.params", "-samprate", "16000",
          "-warp_type", "inverse_linear", "-warp_params", warp, "-c", f"{w}/ids",
          "-di", w, "-do", w, "-ei", "wav", "-eo", "mfc", "-mswav", "yes"])  # fmt: skip
    _run([str(SPHINXTRAIN / "bw"), "-hmmdir", m, "-moddeffn", f"{m}/mdef.txt",
          "-ts2cbfn", ".ptm.", "-feat", "1s_c_d_dd", "-svspec", "0-12/13-25/26-38",
          "-cmn", "current", "-agc", "none", "-dictfn", f"{m}/dict",
          "-fdictfn", f"{m}/noisedict", "-ctlfn", f"{w}/ids", "-lsnfn", f"{w}/trans",
          "-cepdir", w, "-accumdir", w])  # fmt: skip
    _run([str(SPHINXTRAIN / "mllr_solve"), "-meanfn", f"{m}/means", "-varfn",
          f"{m}/variances", "-outmllrfn", f"{w}/mllr_matrix", "-accumdir", w])  # fmt: skip
    return work / "mllr_matrix"


def _sendump_to_mixw(sendump: Path, out: Path) -> None:
    """pocketsphinx's quantised ``sendump`` as a sphinxtrain ``mixture_weights`` file."""
    with sendump.open("rb") as fh:
        fmt = "<I" if struct.unpack("<I", fh.read(4))[0] <= 65536 else ">I"
        fh.seek(0)
        header: dict[str, str] = {}
        _read_str(fh, fmt)  # title
        while (line := _read_str(fh, fmt)) is not None:
            key, *value = line.split()
            header[key] = value[0] if value else ""
        shift, streams = int(header.get("mixw_shift", 10)), int(header["feature_count"])
        densities, senones = (struct.unpack(fmt, fh.read(4))[0] for _ in range(2))
        pdf = np.empty((senones, streams, densities))  # sphinxtrain's mixw layout
        for i in range(streams):
            for j in range(densities):  # stored per stream and codeword: all senones
                q = np.frombuffer(fh.read(senones), "B").astype(np.int64) << shift
                pdf[:, i, j] = np.power(1.0001, -q)  # log base 1.0001, negated
    with out.open("wb") as fh:
        text = b"s3\nversion 1.0\n"
        pad = (len(text) + len(b"endhdr\n")) & 3
        fh.write(text + (b" " * (4 - pad) if pad else b"") + b"endhdr\n")
        fh.write(struct.pack("=i", 0x11223344))
        d1, d2, d3 = pdf.shape
        fh.write(struct.pack("=IIII", d1, d2, d3, d1 * d2 * d3))
        pdf.astype("<f4").tofile(fh)


def _read_str(fh: BinaryIO, fmt: str) -> str | None:
    n = struct.unpack(fmt, fh.read(4))[0]
    return None if n == 0 else fh.read(n)[:-1].decode()


def _run(cmd: list[str]) -> None:
    subprocess.run(cmd, check=True, capture_output=True)


if __name__ == "__main__":
    main()
