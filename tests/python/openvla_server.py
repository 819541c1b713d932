"""A reference OpenVLA REST server for vlamotor's tests.

It serves `POST /act` the way OpenVLA's `deploy.py` does: FastAPI and uvicorn, with
`json_numpy.patch()` so numpy arrays travel as json_numpy objects; the body carries
`image` (uint8 H x W x 3), `instruction` and an optional `unnorm_key`; the answer is the
7-D action as a json_numpy float64 array; and when inference raises, the answer is HTTP
200 with the body "error".

The dummy policy checks the image (uint8, 224 x 224 x 3) and the instruction, and moves the
TCP down 1 cm per step with the gripper open. Every request is appended to --log as one
JSON line.

Usage: openvla_server.py --port P --log FILE [--mode ok|error|slow|short]
"""

import argparse
import json
import time

import json_numpy

json_numpy.patch()

import numpy as np  # noqa: E402
import uvicorn  # noqa: E402
from fastapi import FastAPI  # noqa: E402
from fastapi.responses import JSONResponse  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--log", required=True)
    parser.add_argument("--mode", default="ok")
    args = parser.parse_args()
    app = FastAPI()

    @app.post("/act")
    def act(payload: dict):
        try:
            image = payload["image"]
            instruction = payload["instruction"]
            if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != (224, 224, 3):
                raise ValueError(f"image: expected uint8 (224, 224, 3), got {type(image)}")
            if not isinstance(instruction, str) or not instruction:
                raise ValueError("instruction: expected a non-empty string")
            with open(args.log, "a") as f:
                f.write(json.dumps({
                    "keys": sorted(payload.keys()),
                    "image": [str(image.dtype), list(image.shape)],
                    "instruction": instruction,
                    "unnorm_key": payload.get("unnorm_key"),
                }) + "\n")
            if args.mode == "error":
                raise RuntimeError("the dummy policy was told to fail")
            if args.mode == "slow":
                time.sleep(5)
            action = np.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0, 1.0], dtype=np.float64)
            if args.mode == "short":
                action = action[:3]
            return JSONResponse(action)
        except Exception:  # noqa: BLE001 - deploy.py answers "error" for every failure
            return "error"

    uvicorn.run(app, host="127.0.0.1", port=args.port, log_level="warning")


if __name__ == "__main__":
    main()
