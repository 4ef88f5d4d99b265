"""Synthetic training and test data: personas, instruction wording and task generators (paper, sec:data-generation)."""

from tgpo_embodied.data.personas import Persona, generate_personas
from tgpo_embodied.data.tasks import CATEGORIES, generate_tasks, make_task, task_meta
from tgpo_embodied.data.wording import all_template_ids, check_disjoint

__all__ = ["CATEGORIES", "Persona", "all_template_ids", "check_disjoint", "generate_personas", "generate_tasks",
           "make_task", "task_meta"]
