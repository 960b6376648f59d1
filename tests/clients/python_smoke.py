"""Smoke test of the Python client generated from openapi/openapi.json
(openapi-python-client), against a live server. Run by tests/clients.rs:

    VSYNTH_URL=http://127.0.0.1:PORT VSYNTH_KEY=vsk_... VSYNTH_CLIP=clip.y4m \
    PYTHONPATH=<dir holding the generated vsynth_client package> \
    python3 tests/clients/python_smoke.py

Only the generated client talks to the server: upload an asset, submit a
`background.median` job, wait for it, fetch its output, and read a problem
(a 422 naming its `field`). Prints one `ok ...` line per step; any surprise
is an exception (exit status 1).
"""

import os
import time
from io import BytesIO

from vsynth_client import AuthenticatedClient
from vsynth_client.api.assets import create_asset
from vsynth_client.api.jobs import create_job, get_job, list_kinds
from vsynth_client.api.outputs import get_output
from vsynth_client.models import (
    Asset,
    BackgroundMedian,
    BackgroundMedianInputs,
    BackgroundMedianKind,
    Job,
    JobStatus,
    ParamsBackgroundMedian,
    Problem,
)
from vsynth_client.types import File


def main() -> None:
    client = AuthenticatedClient(
        base_url=os.environ["VSYNTH_URL"], token=os.environ["VSYNTH_KEY"], timeout=60.0
    )
    clip = os.environ["VSYNTH_CLIP"]

    with open(clip, "rb") as f:
        data = f.read()
    r = create_asset.sync_detailed(
        client=client,
        body=File(payload=BytesIO(data), file_name=os.path.basename(clip)),
        filename=os.path.basename(clip),
    )
    asset = r.parsed
    assert r.status_code == 201 and isinstance(asset, Asset), (r.status_code, r.content)
    assert asset.bytes_ == len(data), asset
    print(f"ok upload {asset.id} {asset.bytes_} bytes")

    kinds = list_kinds.sync(client=client)
    median = [k for k in kinds.kinds if k.name == "background.median"]
    assert median and median[0].outputs == ["background"], kinds
    print("ok kinds", len(kinds.kinds))

    job = create_job.sync(
        client=client,
        body=BackgroundMedian(
            kind=BackgroundMedianKind.BACKGROUND_MEDIAN,
            inputs=BackgroundMedianInputs(video=asset.id),
            params=ParamsBackgroundMedian(step=2),
        ),
    )
    assert isinstance(job, Job), job
    assert job.params.to_dict()["step"] == 2, job.params
    print(f"ok submit {job.id} {job.status}")

    deadline = time.monotonic() + 120
    while job.status not in (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELED):
        assert time.monotonic() < deadline, f"job {job.id} did not finish: {job}"
        job = get_job.sync(job.id, client=client, wait=5)
        assert isinstance(job, Job), job
    assert job.status == JobStatus.SUCCEEDED, job.error
    print(f"ok wait {job.status}")

    out = next(o for o in job.outputs if o.name == "background")
    r = get_output.sync_detailed(job.id, "background", client=client)
    assert r.status_code == 200, (r.status_code, r.content[:200])
    assert len(r.content) == out.bytes_, (len(r.content), out)
    assert r.content.startswith(b"\x89PNG"), r.content[:8]
    print(f"ok output background {len(r.content)} bytes {out.media_type}")

    r = create_job.sync_detailed(
        client=client,
        body=BackgroundMedian(
            kind=BackgroundMedianKind.BACKGROUND_MEDIAN,
            inputs=BackgroundMedianInputs(video=asset.id),
            params=ParamsBackgroundMedian(step=0),
        ),
    )
    problem = r.parsed
    assert r.status_code == 422 and isinstance(problem, Problem), (r.status_code, r.content)
    assert problem.field == "params.step", problem
    assert problem.type_.endswith("/validation"), problem
    print(f"ok problem 422 {problem.field}")


if __name__ == "__main__":
    main()
