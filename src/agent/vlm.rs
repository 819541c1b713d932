//! The VLM planner: a vision-language model behind an OpenAI-compatible chat-completions
//! server (OpenAI, vLLM, Ollama, SGLang) writes the repair program.
//!
//! Each attempt is a new conversation: the system prompt, then one user message made from
//! `prompts/repair.md` (instruction, abstraction, observation, objects, skills, feedback)
//! with the scene camera's image attached as a PNG content part. The answer is asked as
//! JSON under the strict schema of the program form (`vlamotor schema --profile strict
//! --scene S`), or as DSL text. A correction ([`Planner::fix`]) continues the conversation:
//! the answer as the assistant's turn, the checker's re-prompt diagnostics verbatim as the
//! user's.

use std::fmt::Write;

use super::abstraction::model_parts_schema;
use super::openai::{ChatClient, ChatError, ChatRequest, Message};
use super::planner::{PlanContext, Planner, PlannerError, PlannerReply, Tokens};
use super::prompts::{Prompts, fill};
use crate::check::schema::{Profile, program_schema};

/// How the model is asked to answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AnswerForm {
    /// JSON under the strict schema (the response format).
    #[default]
    Json,
    /// `.repair` text.
    Dsl,
}

/// The VLM planner.
#[derive(Debug)]
pub struct VlmPlanner {
    client: ChatClient,
    model: String,
    prompts: Prompts,
    answer: AnswerForm,
    conversation: Vec<Message>,
    /// Messages of the conversation already in an earlier reply's record.
    recorded: usize,
    schema: Option<serde_json::Value>,
}

impl VlmPlanner {
    /// A planner that asks `client`'s model.
    pub fn new(client: ChatClient, prompts: Prompts, answer: AnswerForm) -> VlmPlanner {
        let model = client.config().model.clone();
        VlmPlanner {
            client,
            model,
            prompts,
            answer,
            conversation: Vec::new(),
            recorded: 0,
            schema: None,
        }
    }

    /// HTTP requests sent so far.
    pub fn requests_made(&self) -> u32 {
        self.client.requests_made()
    }

    /// The user message of an attempt.
    pub fn attempt_text(&self, context: &PlanContext<'_>) -> String {
        let task = context.task;
        let mut objects = String::new();
        for o in &context.scene.objects {
            let h = o.shape.half_extents();
            let _ = writeln!(
                objects,
                "- `{}`: {}, {:.1} × {:.1} × {:.1} cm{}",
                o.id,
                o.kind,
                h[0] * 200.0,
                h[1] * 200.0,
                h[2] * 200.0,
                if o.fixed { ", fixed" } else { "" }
            );
        }
        let mut skills = String::new();
        for def in context.registry.iter() {
            if def.covers.applies_to(task.kind) {
                let _ = writeln!(skills, "- {}: {}", def.signature(), def.summary());
            }
        }
        let f = &context.abstraction.facts;
        let observation = format!(
            "The attached image is the scene camera's view now. The gripper's tool point is at \
             ({:.3}, {:.3}, {:.3}) m; the hand {}.",
            f.final_tcp[0],
            f.final_tcp[1],
            f.final_tcp[2],
            match context.holding {
                Some(id) => format!("holds `{id}`, so the program starts with it in the hand"),
                None => "holds nothing".to_string(),
            }
        );
        let feedback = context
            .previous
            .map_or_else(|| "none (first attempt)".to_string(), |p| p.to_text());
        let named = format!(
            "task {}: object `{}`{}",
            task.kind.as_str(),
            task.object,
            task.target
                .as_deref()
                .map(|b| format!(", target `{b}`"))
                .unwrap_or_default()
        );
        let instruction = if task.instruction.is_empty() {
            named
        } else {
            format!("{} ({named})", task.instruction)
        };
        let answer_format = match self.answer {
            AnswerForm::Json => self.prompts.answer_json.as_str(),
            AnswerForm::Dsl => self.prompts.answer_dsl.as_str(),
        };
        fill(
            &self.prompts.repair,
            &[
                ("instruction", &instruction),
                ("abstraction", &context.abstraction.to_text()),
                ("observation", &observation),
                ("objects", &objects),
                ("skills", &skills),
                ("feedback", &feedback),
                ("answer_format", answer_format),
            ],
        )
    }

    fn ask(&mut self) -> Result<PlannerReply, PlannerError> {
        self.ask_named("repair_program")
    }

    fn ask_named(&mut self, schema_name: &str) -> Result<PlannerReply, PlannerError> {
        let mut request = ChatRequest::new(self.conversation.clone());
        if let (AnswerForm::Json, Some(schema)) = (self.answer, &self.schema) {
            request = request.with_json_schema(schema_name, schema.clone());
        }
        let record = request.to_record_json();
        // Each reply records the messages it added (the assistant's turns are the answers).
        let messages: Vec<serde_json::Value> = record
            .get("messages")
            .and_then(|m| m.as_array())
            .map(|m| m.iter().skip(self.recorded).cloned().collect())
            .unwrap_or_default();
        self.recorded = self.conversation.len() + 1;
        let answer = self.client.complete(&request).map_err(|e| match e {
            ChatError::BudgetSpent { .. } => PlannerError::Budget(e.to_string()),
            ChatError::Refusal(_) => PlannerError::GaveUp(e.to_string()),
            _ => PlannerError::Server(e.to_string()),
        })?;
        self.conversation
            .push(Message::assistant(answer.content.clone()));
        Ok(PlannerReply {
            truncated: answer.truncated(),
            text: answer.content,
            messages,
            tokens: answer.usage.map(|u| Tokens {
                prompt: u.prompt_tokens,
                completion: u.completion_tokens,
            }),
            requests: answer.requests,
        })
    }
}

impl Planner for VlmPlanner {
    fn name(&self) -> String {
        format!("openai:{}", self.model)
    }

    fn abstract_failure(
        &mut self,
        context: &PlanContext<'_>,
    ) -> Option<Result<PlannerReply, PlannerError>> {
        self.schema = Some(model_parts_schema(context.scene));
        let mut objects = String::new();
        for o in &context.scene.objects {
            let _ = writeln!(objects, "- `{}`: {}", o.id, o.kind);
        }
        let text = fill(
            &self.prompts.abstraction,
            &[
                ("instruction", &context.task.instruction),
                ("abstraction", &context.abstraction.to_text()),
                ("objects", &objects),
            ],
        );
        let mut user = Message::user(text);
        if let Some(png) = context.image_png {
            user = user.with_image_png(png.to_vec());
        }
        self.conversation = vec![Message::system(self.prompts.system.clone()), user];
        self.recorded = 0;
        let answer = self.answer;
        // The abstraction is always JSON, whatever form programs are asked in.
        self.answer = AnswerForm::Json;
        let reply = self.ask_named("failure_abstraction");
        self.answer = answer;
        Some(reply)
    }

    fn wants_image(&self) -> bool {
        true
    }

    fn plan(&mut self, context: &PlanContext<'_>) -> Result<PlannerReply, PlannerError> {
        self.schema = Some(program_schema(
            context.registry,
            Profile::Strict,
            Some(context.scene),
        ));
        let mut user = Message::user(self.attempt_text(context));
        if let Some(png) = context.image_png {
            user = user.with_image_png(png.to_vec());
        }
        self.conversation = vec![Message::system(self.prompts.system.clone()), user];
        self.recorded = 0;
        self.ask()
    }

    fn fix(
        &mut self,
        _context: &PlanContext<'_>,
        diagnostics: &str,
    ) -> Result<PlannerReply, PlannerError> {
        self.conversation
            .push(Message::user(diagnostics.to_string()));
        self.ask()
    }
}
