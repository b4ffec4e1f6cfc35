# One image for every service of the stack; compose runs `eis service NAME` in it.
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY sim ./sim
COPY services ./services
RUN pip install .
VOLUME ["/app/recordings"]
ENTRYPOINT ["eis"]
CMD ["--help"]
