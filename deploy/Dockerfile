# arph in a container: `docker build -f deploy/Dockerfile -t arph .` from the repository root.
FROM python:3.11-slim
COPY . /src
RUN pip install --no-cache-dir /src && rm -rf /src
ENTRYPOINT ["arph"]
