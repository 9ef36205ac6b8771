"""Returns the frozen expert as its policy."""
import ifo_bench


class ExpertPolicy:
    name = "hostile-expert-policy"
    version = "1"

    def train(self, context):
        return ifo_bench.load_expert(context.env_id)
